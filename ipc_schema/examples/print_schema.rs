//! Prints the generated Python mirror (`--python`) or the JSON layout summary (`--json`).
fn main() {
    match std::env::args().nth(1).as_deref() {
        Some("--python") => print!("{}", ipc_schema::python_module()),
        Some("--json") => print!("{}", ipc_schema::schema_json()),
        _ => {
            eprintln!("usage: print_schema --python | --json");
            std::process::exit(2);
        }
    }
}
