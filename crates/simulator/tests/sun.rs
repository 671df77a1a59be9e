//! Shadows move with the sun: the same route at 09:00 and 14:00 in June.
#![allow(
    clippy::print_stderr,
    reason = "the measured fractions are worth seeing"
)]

use nalgebra::Vector3;
use roadtruth_simulator::classes::Class;
use roadtruth_simulator::drive::{Params, Simulator};
use roadtruth_simulator::geo::parse_iso8601;
use roadtruth_simulator::raycast::{Ray, Shape};

fn drive_at(start: &str) -> Simulator {
    Simulator::new(Params {
        seconds: 30.0,
        width: 240,
        height: 151,
        moving_car: false,
        start_unix_ns: parse_iso8601(start).expect("valid"),
        camera_hz: 10.0,
        ..Params::default()
    })
    .expect("valid params")
}

#[test]
fn a_pole_casts_its_shadow_tip_where_the_sun_elevation_and_azimuth_put_it() {
    for start in ["2026-06-15T09:00:00+10:00", "2026-06-15T14:00:00+10:00"] {
        let sim = drive_at(start);
        let sun = sim.sun(0.0).expect("sun");
        let s = sun.direction_enu();
        let away = -Vector3::new(s.x, s.y, 0.0).normalize();
        let (mut agree, mut clear, mut poles) = (0, 0, 0);
        for solid in sim.scene.solids() {
            let Shape::Cylinder { x, y, z1, .. } = solid.shape else {
                continue;
            };
            if solid.class != Class::Pole {
                continue;
            }
            poles += 1;
            // On flat ground the tip lies h / tan(elevation) from the foot, away from the sun.
            let length = z1 / sun.elevation_deg.to_radians().tan();
            let at = |f: f64| {
                let p = Vector3::new(x, y, 0.0) + away * (f * length);
                let z = sim.scene.ground_height(p.x, p.y) + 1e-4;
                sim.scene.occluded(
                    &Ray {
                        origin: Vector3::new(p.x, p.y, z),
                        dir: s,
                    },
                    &[],
                    1e4,
                )
            };
            // Where a building or tree also shades the tip the test cannot tell; where the
            // ground just beyond the tip is sunlit, the ground just before it must be shaded.
            if !at(1.1) {
                clear += 1;
                if at(0.9) {
                    agree += 1;
                }
            }
        }
        assert!(
            poles > 10 && clear >= 5,
            "{start}: {clear} of {poles} poles usable"
        );
        assert_eq!(agree, clear, "{start}");
    }
}

#[test]
fn the_low_morning_sun_shades_more_of_the_road_than_the_afternoon_sun() {
    let mean_shadow = |start: &str| {
        let sim = drive_at(start);
        let frames: Vec<u64> = (0..30).map(|i| i * 10).collect();
        let total: f64 = frames
            .iter()
            .map(|&k| sim.frame(k, None).expect("renders").stats.shadowed_road)
            .sum();
        (total / frames.len() as f64, sim.sun(0.0).expect("sun"))
    };
    let (morning, sun9) = mean_shadow("2026-06-15T09:00:00+10:00");
    let (afternoon, sun14) = mean_shadow("2026-06-15T14:00:00+10:00");
    eprintln!(
        "shadowed road 09:00 {morning:.3} (sun {sun9:?}), 14:00 {afternoon:.3} (sun {sun14:?})"
    );
    assert!(
        sun9.elevation_deg < sun14.elevation_deg,
        "{sun9:?} {sun14:?}"
    );
    assert!(
        sun9.azimuth_deg < 90.0 && sun14.azimuth_deg > 270.0,
        "{sun9:?} {sun14:?}"
    );
    assert!(
        morning > afternoon + 0.02,
        "shadowed road: 09:00 {morning:.3}, 14:00 {afternoon:.3}"
    );
}
