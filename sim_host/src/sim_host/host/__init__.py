"""The sim host's protocol with the controller: the iceoryx2 link and the stepping loop."""
