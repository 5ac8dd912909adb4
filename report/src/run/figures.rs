//! The figures of one run, from its MCAP's messages: the paper's first (its Figs. 1-7: position
//! and attitude against the reference, the errors, the path, the force and torques), then what
//! the paper could not show (each estimated derivative against the truth, the wind, the hops'
//! latencies, the sensors against the truth, the rotors).
//!
//! Every curve's values are fields of the messages the MCAP holds (`TickMessages::from_record`
//! is how the run wrote them), and its `data-mcap` says which: `TOPIC.FIELD[i]`, a sum or
//! difference of such terms, `deg(..)` for degrees, `diff(..)` for the backward difference per
//! second between recorded ticks, `project(x, y, z)` for the path seen in 3D, `X;Y` for a path
//! drawn against itself, `yaw_rate(/state)` for `ψ̇ = (q sin φ + r cos φ) / cos θ`.

use recording::messages::TickMessages;

use super::svg::{Axes, Curve, Figure, Mark, Panel};

/// The 3D path is seen from here (degrees).
const AZIMUTH_DEG: f64 = -60.0;
const ELEVATION_DEG: f64 = 25.0;
/// The derivatives' y axes leave out the first this many seconds: the filters start from zero
/// against a moving error, and their transient would flatten the rest.
const DERIVATIVE_AXES_FROM_S: f64 = 1.0;
/// At most this many events are marked on the time axes.
pub const MAX_MARKS: usize = 200;

/// One figure, with the file it goes to and what it shows.
pub struct Drawn {
    pub file: &'static str,
    pub caption: String,
    pub figure: Figure,
}

/// The run's messages, tick by tick, and its time axis.
pub struct Run {
    pub t_s: Vec<f64>,
    pub ticks: Vec<u64>,
    pub msgs: Vec<TickMessages>,
    pub marks: Vec<Mark>,
    /// The scenario declared sensors beyond the paper's exact measurements.
    pub sensors: bool,
    pub rotors: usize,
}

impl Run {
    fn col(&self, f: impl Fn(&TickMessages) -> f64) -> Vec<f64> {
        self.msgs.iter().map(f).collect()
    }
    fn curve(&self, name: &str, mcap: &str, f: impl Fn(&TickMessages) -> f64) -> Curve {
        Curve::series(name, mcap, &self.t_s, &self.col(f))
    }
    /// `diff(f)`: the backward difference of `f` per second over the recorded ticks between two
    /// samples (`/reference.period_ns` per tick), NaN at the first.
    fn diff(&self, f: impl Fn(&TickMessages) -> f64) -> Vec<f64> {
        let v = self.col(&f);
        (0..v.len())
            .map(|k| {
                if k == 0 {
                    return f64::NAN;
                }
                let span_ticks = (self.ticks[k] - self.ticks[k - 1]) as f64;
                (v[k] - v[k - 1]) / (span_ticks * self.msgs[k].reference.period_ns as f64 * 1e-9)
            })
            .collect()
    }
    fn panel(&self, title: &str, y_label: &str, curves: Vec<Curve>) -> Panel {
        Panel::new(title, "t (s)", y_label, curves).with_marks(&self.marks)
    }
}

const AXES: [&str; 3] = ["x", "y", "z"];
const ANGLES: [&str; 3] = ["roll φ", "pitch θ", "yaw ψ"];

/// Fig. 1: the position against the reference, and the attitude.
fn position_attitude(r: &Run) -> Figure {
    let mut panels: Vec<Panel> = (0..3)
        .map(|i| {
            r.panel(
                &format!("{} and its reference", AXES[i]),
                "m",
                vec![
                    r.curve(&format!("{} (m)", AXES[i]), &format!("/state.pos_world_m[{i}]"), |m| {
                        m.state.pos_world_m[i]
                    }),
                    r.curve(&format!("{}_d (m)", AXES[i]), &format!("/reference.pos_m[{i}]"), |m| m.reference.pos_m[i])
                        .dashed(),
                ],
            )
        })
        .collect();
    for i in 0..3 {
        let mut curves = vec![r.curve(&format!("{} (deg)", ANGLES[i]), &format!("deg(/state.euler_rad[{i}])"), |m| {
            m.state.euler_rad[i].to_degrees()
        })];
        if i == 2 {
            curves.push(r.curve("ψ_d (deg)", "deg(/reference.yaw_rad)", |m| m.reference.yaw_rad.to_degrees()).dashed());
        }
        panels.push(r.panel(ANGLES[i], "deg", curves));
    }
    // Position down the left column, attitude down the right, as the paper's Fig. 1.
    let order = [0, 3, 1, 4, 2, 5];
    let panels = order.iter().map(|&i| panels[i].clone()).collect();
    Figure { title: "Position and attitude (the paper's Fig. 1)".into(), panels, columns: 2 }
}

/// Fig. 2: the position errors per axis, and the heading's.
fn errors(r: &Run) -> Figure {
    let field = ["x_m", "y_m", "z_m"];
    let mut panels: Vec<Panel> = (0..3)
        .map(|i| {
            let f = field[i];
            r.panel(
                &format!("{} error", AXES[i]),
                "m",
                vec![r.curve(&format!("e_{} (m)", AXES[i]), &format!("/tracking_error.{f}"), move |m| {
                    [m.tracking_error.x_m, m.tracking_error.y_m, m.tracking_error.z_m][i]
                })],
            )
        })
        .collect();
    panels.push(r.panel(
        "yaw error",
        "deg",
        vec![r.curve("e_ψ (deg)", "deg(/tracking_error.yaw_rad)", |m| m.tracking_error.yaw_rad.to_degrees())],
    ));
    Figure { title: "Position errors (the paper's Fig. 2)".into(), panels, columns: 2 }
}

/// Figs. 3, 5, 6: the flown path against the reference, in 3D and from above.
fn path(r: &Run) -> Figure {
    let (az, el) = (AZIMUTH_DEG.to_radians(), ELEVATION_DEG.to_radians());
    let projected = |name: &str, topic: &str, field: &str, pos: fn(&TickMessages) -> [f64; 3]| {
        let (u, v): (Vec<f64>, Vec<f64>) = r.msgs.iter().map(|m| super::svg::project(pos(m), az, el)).unzip();
        let mcap = format!("project({topic}.{field}[0], {topic}.{field}[1], {topic}.{field}[2])");
        Curve::series(name, &mcap, &u, &v)
    };
    let mut view = Panel::new(
        &format!("3D, seen from azimuth {AZIMUTH_DEG}°, elevation {ELEVATION_DEG}°"),
        "",
        "",
        vec![
            projected("flown", "/state", "pos_world_m", |m| m.state.pos_world_m),
            projected("reference", "/reference", "pos_m", |m| m.reference.pos_m).dashed(),
        ],
    );
    view.axes = Axes::Projected { azimuth_deg: AZIMUTH_DEG, elevation_deg: ELEVATION_DEG };
    let xy = |name: &str, mcap: [&str; 2], f: fn(&TickMessages) -> [f64; 3]| {
        let x = r.col(|m| f(m)[0]);
        let y = r.col(|m| f(m)[1]);
        Curve::series(name, &format!("{};{}", mcap[0], mcap[1]), &x, &y)
    };
    let top = Panel::new(
        "from above",
        "x (m)",
        "y (m)",
        vec![
            xy("flown", ["/state.pos_world_m[0]", "/state.pos_world_m[1]"], |m| m.state.pos_world_m),
            xy("reference", ["/reference.pos_m[0]", "/reference.pos_m[1]"], |m| m.reference.pos_m).dashed(),
        ],
    );
    Figure {
        title: "The quadrotor's path and the reference (the paper's Figs. 3, 5, 6)".into(),
        panels: vec![view, top],
        columns: 2,
    }
}

/// Figs. 4, 7: u1 (the thrust) and u2..u4 (the torques), as the law asked and as applied.
fn inputs(r: &Run) -> Figure {
    let mut panels = vec![r.panel(
        "u1: thrust",
        "N",
        vec![
            r.curve("raw (N)", "/command.raw_thrust_n", |m| m.command.raw_thrust_n),
            r.curve("applied (N)", "/command.thrust_n", |m| m.command.thrust_n),
        ],
    )];
    for i in 0..3 {
        panels.push(r.panel(
            &format!("u{}: {} torque", i + 2, ["roll", "pitch", "yaw"][i]),
            "N·m",
            vec![
                r.curve("raw (N·m)", &format!("/command.raw_torque_nm[{i}]"), |m| m.command.raw_torque_nm[i]),
                r.curve("applied (N·m)", &format!("/command.torque_nm[{i}]"), |m| m.command.torque_nm[i]),
            ],
        ));
    }
    Figure { title: "Force and torques (the paper's Figs. 4, 7)".into(), panels, columns: 2 }
}

/// One estimated derivative (`estimate ({unit})` from `/estimate.{field}[d]`) against its truth.
fn against_truth(r: &Run, title: &str, unit: &str, (field, d): (&str, usize), truth: Curve) -> Panel {
    let values: Vec<f64> = r
        .msgs
        .iter()
        .map(|m| match field {
            "x_err" => m.estimate.x_err[d],
            "y_err" => m.estimate.y_err[d],
            "z_err" => m.estimate.z_err[d],
            _ => m.estimate.yaw_err[d],
        })
        .collect();
    let estimate = Curve::series(&format!("estimate ({unit})"), &format!("/estimate.{field}[{d}]"), &r.t_s, &values);
    r.panel(title, unit, vec![estimate, truth.dashed()])
}

/// Each estimated derivative of the tracking error against the true one.
fn derivatives(r: &Run) -> Figure {
    let mut panels = Vec::new();
    for (i, axis) in ["x", "y"].into_iter().enumerate() {
        let field = format!("{axis}_err");
        let jerk_true: Vec<f64> = r
            .diff(|m| m.state.acc_world_mps2[i])
            .iter()
            .zip(&r.msgs)
            .map(|(d, m)| d - m.reference.jerk_mps3[i])
            .collect();
        panels.push(against_truth(
            r,
            &format!("{axis}: first derivative"),
            "m/s",
            (&field, 1),
            r.curve("true (m/s)", &format!("/state.vel_world_mps[{i}] - /reference.vel_mps[{i}]"), |m| {
                m.state.vel_world_mps[i] - m.reference.vel_mps[i]
            }),
        ));
        panels.push(against_truth(
            r,
            &format!("{axis}: second derivative"),
            "m/s²",
            (&field, 2),
            r.curve("true (m/s²)", &format!("/state.acc_world_mps2[{i}] - /reference.acc_mps2[{i}]"), |m| {
                m.state.acc_world_mps2[i] - m.reference.acc_mps2[i]
            }),
        ));
        panels.push(against_truth(
            r,
            &format!("{axis}: third derivative"),
            "m/s³",
            (&field, 3),
            Curve::series(
                "true, differenced (m/s³)",
                &format!("diff(/state.acc_world_mps2[{i}]) - /reference.jerk_mps3[{i}]"),
                &r.t_s,
                &jerk_true,
            ),
        ));
    }
    panels.push(against_truth(
        r,
        "z: first derivative",
        "m/s",
        ("z_err", 1),
        r.curve("true (m/s)", "/state.vel_world_mps[2] - /reference.vel_mps[2]", |m| {
            m.state.vel_world_mps[2] - m.reference.vel_mps[2]
        }),
    ));
    // ψ̇ = (q sin φ + r cos φ) / cos θ (the paper's (3)); tilted 20° in the wind, r alone is not it.
    panels.push(against_truth(
        r,
        "ψ: first derivative",
        "rad/s",
        ("yaw_err", 1),
        r.curve("true (rad/s)", "yaw_rate(/state) - /reference.yaw_rate_rad_s", |m| {
            let [phi, theta, _] = m.state.euler_rad;
            let rates =
                lockstep::frames::euler_rates(phi.sin_cos(), theta.tan(), theta.cos(), m.state.omega_body_rad_s);
            rates[2] - m.reference.yaw_rate_rad_s
        }),
    ));
    for p in &mut panels {
        p.y_from = Some(DERIVATIVE_AXES_FROM_S);
    }
    Figure {
        title: format!(
            "The estimator's derivatives against the truth (57)-(58); y axes from {DERIVATIVE_AXES_FROM_S} s"
        ),
        panels,
        columns: 2,
    }
}

fn wind(r: &Run) -> Figure {
    let three = |unit: &str, field: &str, f: fn(&TickMessages) -> [f64; 3]| -> Vec<Curve> {
        (0..3)
            .map(|i| r.curve(&format!("{} ({unit})", AXES[i]), &format!("/disturbance.{field}[{i}]"), move |m| f(m)[i]))
            .collect()
    };
    Figure {
        title: "The wind".into(),
        panels: vec![
            r.panel("force on the vehicle d_F", "N", three("N", "force_world_n", |m| m.disturbance.force_world_n)),
            r.panel("air velocity", "m/s", three("m/s", "wind_world_mps", |m| m.disturbance.wind_world_mps)),
        ],
        columns: 1,
    }
}

fn timing(r: &Run) -> Figure {
    Figure {
        title: "Hop latencies (wall clock)".into(),
        panels: vec![
            r.panel(
                "each role's hop",
                "µs",
                vec![
                    r.curve("plant (µs)", "/timing.plant_us", |m| m.timing.plant_us),
                    r.curve("estimator (µs)", "/timing.estimator_us", |m| m.timing.estimator_us),
                    r.curve("controller (µs)", "/timing.controller_us", |m| m.timing.controller_us),
                ],
            ),
            r.panel("the whole tick", "µs", vec![r.curve("tick (µs)", "/timing.tick_us", |m| m.timing.tick_us)]),
        ],
        columns: 1,
    }
}

fn sensors(r: &Run) -> Figure {
    let mut panels: Vec<Panel> = (0..3)
        .map(|i| {
            r.panel(
                &format!("position {}", AXES[i]),
                "m",
                vec![
                    r.curve("reading (m)", &format!("/measurement.pos_world_m[{i}]"), |m| m.measurement.pos_world_m[i]),
                    r.curve("true (m)", &format!("/state.pos_world_m[{i}]"), |m| m.state.pos_world_m[i]).dashed(),
                ],
            )
        })
        .collect();
    panels.push(r.panel(
        "yaw",
        "rad",
        vec![
            r.curve("reading (rad)", "/measurement.yaw_rad", |m| m.measurement.yaw_rad),
            r.curve("true (rad)", "/state.euler_rad[2]", |m| m.state.euler_rad[2]).dashed(),
        ],
    ));
    for i in 0..3 {
        panels.push(r.panel(
            &format!("gyroscope {}", ["p", "q", "r"][i]),
            "rad/s",
            vec![
                r.curve("reading (rad/s)", &format!("/measurement.gyro_body_rad_s[{i}]"), |m| {
                    m.measurement.gyro_body_rad_s[i]
                }),
                r.curve("true (rad/s)", &format!("/state.omega_body_rad_s[{i}]"), |m| m.state.omega_body_rad_s[i])
                    .dashed(),
            ],
        ));
    }
    Figure { title: "The sensors' readings against the truth".into(), panels, columns: 2 }
}

fn rotors(r: &Run) -> Figure {
    let mut curves = Vec::new();
    for i in 0..r.rotors {
        curves.push(r.curve(&format!("rotor {i} (rad/s)"), &format!("/state.rotor_speed_rad_s[{i}]"), move |m| {
            m.state.rotor_speed_rad_s.get(i).copied().unwrap_or(f64::NAN)
        }));
    }
    let targets = (0..r.rotors).map(|i| {
        r.curve(&format!("target {i} (rad/s)"), &format!("/state.rotor_target_rad_s[{i}]"), move |m| {
            m.state.rotor_target_rad_s.get(i).copied().unwrap_or(f64::NAN)
        })
        .dashed()
    });
    curves.extend(targets);
    Figure {
        title: "The rotors and the battery".into(),
        panels: vec![
            r.panel("rotor speeds and their targets", "rad/s", curves),
            r.panel("battery", "V", vec![r.curve("voltage (V)", "/state.battery_v", |m| m.state.battery_v)]),
        ],
        columns: 1,
    }
}

/// Every figure of the run, the paper's first.
pub fn all(r: &Run) -> Vec<Drawn> {
    let drawn = |file, caption: &str, figure| Drawn { file, caption: caption.into(), figure };
    let mut out = vec![
        drawn(
            "fig1-position-attitude.svg",
            "Position against the reference, and the attitude (paper, Fig. 1).",
            position_attitude(r),
        ),
        drawn("fig2-errors.svg", "Position errors per axis and the yaw error (paper, Fig. 2).", errors(r)),
        drawn("fig3-path.svg", "The path flown and the reference (paper, Figs. 3, 5 and 6).", path(r)),
        drawn(
            "fig4-inputs.svg",
            "u1..u4: the thrust and the torques, as the law asked (raw) and as applied (paper, Figs. 4 and 7).",
            inputs(r),
        ),
        drawn(
            "derivatives.svg",
            "Each estimated derivative of the tracking error against the true one.",
            derivatives(r),
        ),
        drawn("wind.svg", "The wind: the force on the vehicle and the air's velocity.", wind(r)),
        drawn("timing.svg", "Each hop's latency and the whole tick's, wall clock.", timing(r)),
    ];
    if r.sensors {
        out.push(drawn("sensors.svg", "Each sensor's reading against the truth it measures.", sensors(r)));
    }
    if r.rotors > 0 {
        out.push(drawn("rotors.svg", "Each rotor's speed against its target, and the battery.", rotors(r)));
    }
    out
}
