use dmpwalk::dmp::*;
use dmpwalk::gait::model::*;
use dmpwalk::gait::pattern::*;
use dmpwalk::gait::task::*;
use dmpwalk::generalize::period_rmse;
use dmpwalk::robot::RobotModel;
use nalgebra::{DMatrix, DVector};

fn pattern(s: f64, v: f64, com: f64) -> ReferencePattern {
    ReferencePattern::new(
        GaitParameters::from_speed(s, v, 0.18, 0.56, 0.04, 0.0, 0.56 + com).unwrap(),
    )
    .unwrap()
}

fn main() {
    let robot = RobotModel::load("configs/robot.toml").unwrap();
    let com = robot.com_height_above_hip(0.56);
    let args: Vec<f64> = std::env::args()
        .skip(1)
        .map(|a| a.parse().unwrap())
        .collect();
    let feat = args[0] as usize; // 0: ln T, 1: 1/T, 2: T
    let demo_periods: Vec<f64> = args[1..].to_vec();
    let s0 = 0.2;
    // learn demos
    let mut demos = vec![];
    for &t in &demo_periods {
        let p = pattern(s0, s0 / t, com);
        let d = p.sample(1000.0, 1).unwrap();
        let m = learn_gait(
            &d,
            &DmpParams::default(),
            PeriodSpec::SinglePeriod,
            Provenance::default(),
        )
        .unwrap();
        let gm = GaitModel::new(m, com).unwrap();
        demos.push((t, gm));
    }
    let x_of = |t: f64| match feat {
        0 => (t / 0.7).ln(),
        1 => 0.7 / t,
        _ => t / 0.7,
    };
    let dd = demos.len();
    let design = DMatrix::from_fn(dd, dd, |i, k| x_of(demos[i].0).powi(k as i32));
    let inv = design.clone().try_inverse().unwrap();
    // per demo: vector of quantities
    let quant = |gm: &GaitModel| -> Vec<f64> {
        let e = gm.base();
        let mut q = vec![];
        for (pi, p) in gm.learned().primitives().iter().enumerate() {
            let leg = pi / 3;
            let ax = pi % 3;
            let side = if leg == 0 { 1.0 } else { -1.0 };
            let sway = lipm_sway_amplitude(
                e.step_width,
                e.step_period(),
                e.double_support_fraction,
                e.hip_height + com,
            );
            let (a, b) = match ax {
                0 => (p.amplitude / e.step_length, p.goal),
                1 => (p.amplitude / sway, p.goal - side * 0.5 * e.step_width),
                _ => (
                    p.amplitude / e.clearance,
                    p.goal - p.amplitude + e.hip_height,
                ),
            };
            q.push(a);
            q.push(b);
            q.extend_from_slice(&p.weights);
        }
        q
    };
    let qs: Vec<Vec<f64>> = demos.iter().map(|(_, g)| quant(g)).collect();
    let nq = qs[0].len();
    let coef: Vec<DVector<f64>> = (0..nq)
        .map(|j| &inv * DVector::from_fn(dd, |i, _| qs[i][j]))
        .collect();
    let steps = [0.10, 0.15, 0.20, 0.25, 0.30];
    let speeds = [0.1428, 0.2143, 0.2857, 0.3571, 0.4286];
    let base = &demos[0].1;
    let mut worst: f64 = 0.0;
    for &s in &steps {
        for &v in &speeds {
            let t = s / v;
            let x = x_of(t);
            let q: Vec<f64> = coef
                .iter()
                .map(|c| (0..dd).map(|k| c[k] * x.powi(k as i32)).sum())
                .collect();
            let sway = lipm_sway_amplitude(0.18, t, 0.0, 0.56 + com);
            let mut prims = vec![];
            let n = 50;
            for (pi, p) in base.learned().primitives().iter().enumerate() {
                let leg = pi / 3;
                let ax = pi % 3;
                let side = if leg == 0 { 1.0 } else { -1.0 };
                let off = pi * (n + 2);
                let (a, b) = (q[off], q[off + 1]);
                let (r, g) = match ax {
                    0 => (a * s, b),
                    1 => (a * sway, b + side * 0.09),
                    _ => {
                        let r = a * 0.04;
                        (r, b - 0.56 + r)
                    }
                };
                prims.push(LearnedPrimitive {
                    name: p.name.clone(),
                    goal: g,
                    amplitude: r,
                    phase_offset: p.phase_offset,
                    weights: q[off + 2..off + 2 + n].to_vec(),
                });
            }
            let lm = LearnedModel::new(
                *base.learned().params(),
                2.0 * t,
                Provenance::default(),
                prims,
            )
            .unwrap();
            let gm = GaitModel::new(lm, com).unwrap();
            let roll = gm.rollout(&TaskRequest::of(gm.base()), 2, 1e-3).unwrap();
            let orig = pattern(s, v, com);
            let period = orig.cycle_period();
            let reference = orig.sample(1000.0, 1).unwrap();
            let e = period_rmse(&reference, 0.0, &roll, period, period, 1000);
            let m = 0.5 * (e[0] + e[1]);
            worst = worst.max(m);
            print!("{:7.3} ", m * 1e3);
        }
        println!();
    }
    println!("worst {:.3} mm", worst * 1e3);
}
