//! The biped's two legs, and a value per leg.
//!
//! [`Leg`] is the one leg type of the project: the DMPs' phase convention (the right leg half a
//! cycle behind the left), the kinematics' side (the left hip at +y) and the wire's per-foot
//! index (`ipc_schema::LEFT`, `RIGHT`) are all properties of it. [`PerLeg`] holds one value per
//! leg and is indexed by a `Leg`, never by a bare number.
//!
//! ```
//! use dmpwalk_core::leg::{Leg, PerLeg};
//! let mut lift = PerLeg::splat(0.0);
//! lift[Leg::Right] = 0.04;
//! assert_eq!(lift[Leg::Left.other()], 0.04);
//! assert_eq!(lift.map(|z| z > 0.0), PerLeg { left: false, right: true });
//! ```

use core::f64::consts::PI;
use core::ops::{Index, IndexMut};

use ipc_schema::LEG_JOINTS;

/// A leg of the biped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Leg {
    /// The leg whose hip is at +y; the oscillator's phase φ is its phase.
    Left = 0,
    /// The leg whose hip is at −y; its phase is φ + π, half a cycle behind the left.
    Right = 1,
}

const _: () = assert!(Leg::Left as usize == ipc_schema::LEFT);
const _: () = assert!(Leg::Right as usize == ipc_schema::RIGHT);

impl Leg {
    /// Both legs, left first (the order of every per-foot array on the wire).
    pub const BOTH: [Leg; 2] = [Leg::Left, Leg::Right];

    /// Index into the wire's per-foot arrays (`ipc_schema::LEFT` / `RIGHT`).
    pub const fn index(self) -> usize {
        self as usize
    }

    /// The other leg.
    pub const fn other(self) -> Leg {
        match self {
            Leg::Left => Leg::Right,
            Leg::Right => Leg::Left,
        }
    }

    /// Offset of this leg's joints in a wire-order joint array.
    pub const fn joint_offset(self) -> usize {
        self as usize * LEG_JOINTS
    }

    /// +1 for the left leg, −1 for the right: the sign of the hip centre's y.
    pub const fn sign(self) -> f64 {
        match self {
            Leg::Left => 1.0,
            Leg::Right => -1.0,
        }
    }

    /// Offset of this leg's phase from the oscillator's: 0 or π.
    pub const fn phase_offset(self) -> f64 {
        match self {
            Leg::Left => 0.0,
            Leg::Right => PI,
        }
    }

    /// "left" or "right" (column and field names).
    pub const fn name(self) -> &'static str {
        match self {
            Leg::Left => "left",
            Leg::Right => "right",
        }
    }
}

impl core::fmt::Display for Leg {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// One value per leg.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Hash, serde::Serialize)]
pub struct PerLeg<T> {
    /// The left leg's.
    pub left: T,
    /// The right leg's.
    pub right: T,
}

impl<T> PerLeg<T> {
    /// Each leg's value from `f`.
    pub fn from_fn(mut f: impl FnMut(Leg) -> T) -> Self {
        Self {
            left: f(Leg::Left),
            right: f(Leg::Right),
        }
    }

    /// From a per-foot array in wire order (`[left, right]`).
    pub fn from_array([left, right]: [T; 2]) -> Self {
        Self { left, right }
    }

    /// As a per-foot array in wire order (`[left, right]`).
    pub fn into_array(self) -> [T; 2] {
        [self.left, self.right]
    }

    /// `f` applied to each leg's value.
    pub fn map<U>(self, mut f: impl FnMut(T) -> U) -> PerLeg<U> {
        PerLeg {
            left: f(self.left),
            right: f(self.right),
        }
    }

    /// References to both values.
    pub const fn as_ref(&self) -> PerLeg<&T> {
        PerLeg {
            left: &self.left,
            right: &self.right,
        }
    }

    /// Each leg with its value, left first.
    pub fn iter(&self) -> impl Iterator<Item = (Leg, &T)> {
        [(Leg::Left, &self.left), (Leg::Right, &self.right)].into_iter()
    }
}

impl<T: Copy> PerLeg<T> {
    /// The same value for both legs.
    pub const fn splat(value: T) -> Self {
        Self {
            left: value,
            right: value,
        }
    }

    /// `leg`'s value.
    pub const fn leg(&self, leg: Leg) -> T {
        match leg {
            Leg::Left => self.left,
            Leg::Right => self.right,
        }
    }
}

impl<T> Index<Leg> for PerLeg<T> {
    type Output = T;

    fn index(&self, leg: Leg) -> &T {
        match leg {
            Leg::Left => &self.left,
            Leg::Right => &self.right,
        }
    }
}

impl<T> IndexMut<Leg> for PerLeg<T> {
    fn index_mut(&mut self, leg: Leg) -> &mut T {
        match leg {
            Leg::Left => &mut self.left,
            Leg::Right => &mut self.right,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn legs_match_the_wire_and_each_other() {
        for leg in Leg::BOTH {
            assert_eq!(leg.other().other(), leg);
            assert_ne!(leg.other(), leg);
            assert_eq!(leg.joint_offset(), leg.index() * LEG_JOINTS);
        }
        assert_eq!(Leg::Left.index(), ipc_schema::LEFT);
        assert_eq!(Leg::Right.sign(), -1.0);
        assert_eq!(Leg::Right.phase_offset(), PI);
    }

    #[test]
    fn per_leg_round_trips_the_wire_order() {
        let v = PerLeg::from_array([1, 2]);
        assert_eq!((v[Leg::Left], v[Leg::Right]), (1, 2));
        assert_eq!(v.into_array(), [1, 2]);
        assert_eq!(PerLeg::from_fn(Leg::index), PerLeg { left: 0, right: 1 });
        let legs: Vec<Leg> = v.iter().map(|(leg, _)| leg).collect();
        assert_eq!(legs, Leg::BOTH);
    }
}
