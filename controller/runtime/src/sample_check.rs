//! Sensor-sample validation at the edge of the loop: whatever arrives, only finite, plausible,
//! in-sequence samples reach the control law.

use ipc_schema::{SensorSample, SCHEMA_VERSION};

/// What a sample check concluded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SampleVerdict {
    /// A new, valid sample.
    Fresh,
    /// The same `seq` as the last accepted sample (a resend while the peer waits): answer it
    /// again, do not integrate.
    Duplicate,
    /// Refused; the reason says why.
    Rejected(RejectReason),
}

/// Why a sample was refused. Small and `Copy`: produced inside the tick.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RejectReason {
    /// A value is NaN or infinite.
    NonFinite,
    /// A value is outside the physically plausible range.
    OutOfRange,
    /// `seq` went backwards.
    SeqBackwards,
    /// `seq` jumped ahead by more than the allowed gap.
    SeqJump,
    /// The publisher speaks another schema version.
    SchemaVersion,
    /// Time went backwards.
    TimeBackwards,
}

/// Limits of plausibility (beyond any joint's range or speed on this robot).
const MAX_ABS_Q: f64 = 2.0 * core::f64::consts::PI;
const MAX_ABS_QD: f64 = 100.0;
const MAX_ABS_TAU: f64 = 10_000.0;
const MAX_ABS_POSITION: f64 = 1.0e4;
const MAX_FOOT_FORCE: f64 = 1.0e5;
/// Simulated or robot time (s): about 31 years, a clock that was never started or set wrong.
const MAX_TIME: f64 = 1.0e9;
/// Pelvis speed (m/s) and IMU rate (rad/s): far beyond any fall of a 1 m robot.
const MAX_ABS_RATE: f64 = 1.0e3;
/// IMU acceleration (m/s²): a thousand g, beyond any impact the sensor reports.
const MAX_ABS_ACCELERATION: f64 = 1.0e4;
/// Slack of a unit quaternion's components (rounding in the publisher's normalisation).
const QUATERNION_SLACK: f64 = 1e-6;
/// Largest |‖q‖² − 1| of the pelvis quaternion: a publisher that normalises it in f32 stays
/// well inside; a quaternion that is not one (or a misread field) is far outside.
const QUATERNION_NORM_TOLERANCE: f64 = 1e-3;

fn all_finite_within(values: &[f64], limit: f64) -> Result<(), RejectReason> {
    for &v in values {
        if !v.is_finite() {
            return Err(RejectReason::NonFinite);
        }
        if v.abs() > limit {
            return Err(RejectReason::OutOfRange);
        }
    }
    Ok(())
}

fn check_values(s: &SensorSample) -> Result<(), RejectReason> {
    if s.schema_version != SCHEMA_VERSION {
        return Err(RejectReason::SchemaVersion);
    }
    all_finite_within(&[s.time], MAX_TIME)?;
    if s.time < 0.0 {
        return Err(RejectReason::OutOfRange);
    }
    all_finite_within(&s.q, MAX_ABS_Q)?;
    all_finite_within(&s.qd, MAX_ABS_QD)?;
    all_finite_within(&s.tau, MAX_ABS_TAU)?;
    all_finite_within(&s.pelvis_position, MAX_ABS_POSITION)?;
    all_finite_within(&s.pelvis_velocity, MAX_ABS_RATE)?;
    all_finite_within(&s.imu_angular_velocity, MAX_ABS_RATE)?;
    all_finite_within(&s.imu_acceleration, MAX_ABS_ACCELERATION)?;
    all_finite_within(&s.pelvis_orientation, 1.0 + QUATERNION_SLACK)?;
    let n2: f64 = s.pelvis_orientation.iter().map(|v| v * v).sum();
    if (n2 - 1.0).abs() > QUATERNION_NORM_TOLERANCE {
        return Err(RejectReason::OutOfRange);
    }
    all_finite_within(&s.foot_force, MAX_FOOT_FORCE)?;
    if s.foot_force.iter().any(|&f| f < 0.0) || s.foot_contact.iter().any(|&c| c > 1) {
        return Err(RejectReason::OutOfRange);
    }
    Ok(())
}

/// Tracks the sample sequence and validates each sample.
#[derive(Debug, Clone, Default)]
pub struct SampleChecker {
    last: Option<(u64, f64)>,
    /// The largest forward jump of `seq` accepted (samples lost in between), 0 = any.
    max_gap: u64,
    /// Samples accepted.
    pub fresh: u64,
    /// Duplicates seen.
    pub duplicates: u64,
    /// Samples rejected.
    pub rejected: u64,
    /// The last rejection.
    pub last_reject: Option<RejectReason>,
}

impl SampleChecker {
    /// A checker that accepts forward jumps of `seq` up to `max_gap` (0: any). In lockstep the
    /// sequence advances by exactly one; in realtime mode a slow tick can miss a few samples.
    pub fn new(max_gap: u64) -> Self {
        Self {
            max_gap,
            ..Self::default()
        }
    }

    /// Forgets the sequence (a new peer starts counting again).
    pub fn reset_sequence(&mut self) {
        self.last = None;
    }

    /// Checks one sample; allocation-free.
    pub fn check(&mut self, s: &SensorSample) -> SampleVerdict {
        let verdict = self.verdict(s);
        match verdict {
            SampleVerdict::Fresh => {
                self.fresh += 1;
                self.last = Some((s.seq, s.time));
            }
            SampleVerdict::Duplicate => self.duplicates += 1,
            SampleVerdict::Rejected(r) => {
                self.rejected += 1;
                self.last_reject = Some(r);
            }
        }
        verdict
    }

    fn verdict(&self, s: &SensorSample) -> SampleVerdict {
        if let Err(r) = check_values(s) {
            return SampleVerdict::Rejected(r);
        }
        if let Some((seq, time)) = self.last {
            if s.seq == seq {
                return SampleVerdict::Duplicate;
            }
            if s.seq < seq {
                return SampleVerdict::Rejected(RejectReason::SeqBackwards);
            }
            if self.max_gap > 0 && s.seq - seq > self.max_gap {
                return SampleVerdict::Rejected(RejectReason::SeqJump);
            }
            if s.time <= time {
                return SampleVerdict::Rejected(RejectReason::TimeBackwards);
            }
        }
        SampleVerdict::Fresh
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn good(seq: u64) -> SensorSample {
        let mut s = SensorSample::zeroed();
        s.seq = seq;
        s.time = seq as f64 * 1e-3;
        s.pelvis_orientation = [1.0, 0.0, 0.0, 0.0];
        s.schema_version = SCHEMA_VERSION;
        s
    }

    #[test]
    fn sequence_rules() {
        let mut c = SampleChecker::new(1);
        assert_eq!(c.check(&good(0)), SampleVerdict::Fresh);
        assert_eq!(c.check(&good(1)), SampleVerdict::Fresh);
        assert_eq!(c.check(&good(1)), SampleVerdict::Duplicate);
        assert_eq!(
            c.check(&good(0)),
            SampleVerdict::Rejected(RejectReason::SeqBackwards)
        );
        assert_eq!(
            c.check(&good(5)),
            SampleVerdict::Rejected(RejectReason::SeqJump)
        );
        assert_eq!(c.check(&good(2)), SampleVerdict::Fresh);
        assert_eq!((c.fresh, c.duplicates, c.rejected), (3, 1, 2));
    }

    #[test]
    fn corrupt_values_are_rejected() {
        type Corruption = fn(&mut SensorSample);
        let cases: [(Corruption, RejectReason); 7] = [
            (|s| s.q[3] = f64::NAN, RejectReason::NonFinite),
            (|s| s.qd[0] = f64::INFINITY, RejectReason::NonFinite),
            (|s| s.q[7] = 40.0, RejectReason::OutOfRange),
            (
                |s| s.pelvis_orientation = [0.5, 0.0, 0.0, 0.0],
                RejectReason::OutOfRange,
            ),
            (|s| s.foot_force[1] = -3.0, RejectReason::OutOfRange),
            (|s| s.time = f64::NEG_INFINITY, RejectReason::NonFinite),
            (|s| s.schema_version = 99, RejectReason::SchemaVersion),
        ];
        for (corrupt, reason) in cases {
            let mut c = SampleChecker::new(0);
            let mut s = good(3);
            corrupt(&mut s);
            assert_eq!(c.check(&s), SampleVerdict::Rejected(reason));
        }
    }
}
