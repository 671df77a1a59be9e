//! Condition measures (SPEC §4 step 10) on synthetic images and the NREL SPA example.

use image::{Rgb, RgbImage};
use roadtruth_pipeline::conditions::{
    Atmosphere, CameraView, ConditionParams, ShadowClass, SuggestedCondition, conditions,
    conditions_with_shade, exposure, shadow_spread, sun_position, sun_position_with,
};
use roadtruth_pipeline::shade::ShadeSample;
use roadtruth_types::Stamp;

/// Sydney (Camperdown), where the synthetic drives are placed.
const SYDNEY: (f64, f64, f64) = (-33.888, 151.187, 40.0);
/// 2026-06-21 07:45 AEST (21:45 UTC the day before): the winter sun just above the horizon.
const SYDNEY_WINTER_MORNING: Stamp = Stamp::from_ns(1_781_991_900 * 1_000_000_000);
/// 2026-01-15 13:00 AEDT: the summer sun high in the north.
const SYDNEY_SUMMER_NOON: Stamp = Stamp::from_ns(1_768_442_400 * 1_000_000_000);

fn grey(width: u32, height: u32, level: u8) -> RgbImage {
    RgbImage::from_pixel(width, height, Rgb([level; 3]))
}

fn all_pixels(img: &RgbImage) -> Vec<(u32, u32)> {
    (0..img.height())
        .flat_map(|v| (0..img.width()).map(move |u| (u, v)))
        .collect()
}

fn camera(heading_deg: f64) -> CameraView {
    CameraView {
        heading_deg,
        pitch_deg: 0.0,
        hfov_deg: 80.0,
        vfov_deg: 30.0,
    }
}

/// Reda & Andreas (2004), the SPA paper's worked example (its table A5.1).
#[test]
fn sun_position_reproduces_the_nrel_spa_example() {
    // 2003-10-17 12:30:30 at UTC−7 is 19:30:30 UTC.
    let t = Stamp::from_ns(1_066_419_030 * 1_000_000_000);
    let air = Atmosphere {
        pressure_hpa: 820.0,
        temperature_c: 11.0,
    };
    let p = sun_position_with(t, 39.742_476, -105.1786, 1830.14, air, 67.0).expect("valid place");
    let zenith = 90.0 - p.elevation_deg;
    assert!((zenith - 50.111_62).abs() < 1e-4, "zenith {zenith:.6}");
    assert!(
        (p.azimuth_deg - 194.340_24).abs() < 1e-4,
        "azimuth {:.6}",
        p.azimuth_deg
    );
    // The defaults (standard atmosphere at 1830 m, ΔT estimated) move it by hundredths at most.
    let d = sun_position(t, 39.742_476, -105.1786, 1830.14).expect("valid place");
    assert!((d.elevation_deg - p.elevation_deg).abs() < 0.01, "{d:?}");
    assert!((d.azimuth_deg - p.azimuth_deg).abs() < 0.01, "{d:?}");
}

#[test]
fn an_impossible_latitude_has_no_sun_position() {
    assert!(sun_position(SYDNEY_WINTER_MORNING, 123.0, 0.0, 0.0).is_none());
    assert!(sun_position(SYDNEY_WINTER_MORNING, f64::NAN, 0.0, 0.0).is_none());
}

#[test]
fn an_all_white_image_is_entirely_over_exposed_and_poorly_exposed() {
    let p = ConditionParams::default();
    let white = grey(64, 48, 255);
    let e = exposure(&white, &p);
    assert!((e.over_exposed_fraction - 1.0).abs() < 1e-12, "{e:?}");
    assert!(e.under_exposed_fraction.abs() < 1e-12);
    assert!((e.mean_luma - 255.0).abs() < 1e-9);
    let c = conditions(&white, &[], SYDNEY_WINTER_MORNING, None, None, &p);
    assert_eq!(c.suggested, SuggestedCondition::PoorExposure);
}

#[test]
fn a_black_image_is_under_exposed_and_a_mid_grey_one_is_good() {
    let p = ConditionParams::default();
    let e = exposure(&grey(10, 10, 0), &p);
    assert!((e.under_exposed_fraction - 1.0).abs() < 1e-12, "{e:?}");
    // A quarter clipped white over mid grey: 25 % over-exposed.
    let mut img = grey(20, 20, 128);
    for v in 0..10 {
        for u in 0..10 {
            img.put_pixel(u, v, Rgb([255; 3]));
        }
    }
    let e = exposure(&img, &p);
    assert!((e.over_exposed_fraction - 0.25).abs() < 1e-12, "{e:?}");
    let good = conditions(
        &grey(20, 20, 120),
        &[],
        SYDNEY_WINTER_MORNING,
        None,
        None,
        &p,
    );
    assert_eq!(good.suggested, SuggestedCondition::GoodQuality);
    assert_eq!(good.sun, None);
    assert_eq!(good.sun_in_view, None);
}

#[test]
fn luma_is_rec601() {
    let p = ConditionParams::default();
    let e = exposure(&RgbImage::from_pixel(2, 2, Rgb([0, 255, 0])), &p);
    assert!((e.mean_luma - 0.587 * 255.0).abs() < 1e-9, "{e:?}");
}

/// A road half in sun (luma ~190) and half in shadow (~60) against a uniform road (~125 ± 8).
#[test]
fn a_shadowed_road_spreads_wide_and_bimodal_and_a_uniform_one_does_not() {
    let (w, h) = (100, 60);
    let mut shadowed = RgbImage::new(w, h);
    let mut uniform = RgbImage::new(w, h);
    for (u, v, px) in shadowed.enumerate_pixels_mut() {
        let noise = ((u * 7 + v * 13) % 17) as u8; // 0..16, deterministic texture
        *px = Rgb([if u < w / 2 { 52 + noise } else { 182 + noise }; 3]);
        uniform.put_pixel(u, v, Rgb([117 + noise; 3]));
    }
    let road = all_pixels(&shadowed);
    let s = shadow_spread(&shadowed, &road).expect("road pixels");
    let f = shadow_spread(&uniform, &road).expect("road pixels");
    assert_eq!(s.samples, (w * h) as usize);
    assert!(s.spread > 100.0, "{s:?}");
    assert!(s.bimodality > 0.95, "{s:?}");
    assert!(f.spread < 20.0, "{f:?}");
    assert!(f.bimodality < 0.8, "{f:?}");

    let p = ConditionParams::default();
    let cs = conditions(&shadowed, &road, SYDNEY_WINTER_MORNING, None, None, &p);
    let cf = conditions(&uniform, &road, SYDNEY_WINTER_MORNING, None, None, &p);
    assert_eq!(cs.shadow_class, Some(ShadowClass::Strong));
    assert_eq!(cf.shadow_class, Some(ShadowClass::None));
    // Too few road pixels leave the class unknown; none at all leave the spread unknown too.
    let few = conditions(
        &shadowed,
        &road[..50],
        SYDNEY_WINTER_MORNING,
        None,
        None,
        &p,
    );
    assert!(few.shadow.is_some());
    assert_eq!(few.shadow_class, None);
    assert_eq!(shadow_spread(&shadowed, &[(w, 0), (0, h)]), None);
}

#[test]
fn a_camera_facing_the_low_sun_sees_it_and_suggests_direct_sunlight() {
    let p = ConditionParams::default();
    let (lat, lon, alt) = SYDNEY;
    let sun = sun_position(SYDNEY_WINTER_MORNING, lat, lon, alt).expect("valid place");
    assert!(
        sun.elevation_deg > 2.0 && sun.elevation_deg < 12.0,
        "{sun:?}"
    );
    assert!(sun.azimuth_deg > 45.0 && sun.azimuth_deg < 90.0, "{sun:?}");

    let img = grey(40, 30, 120);
    let facing = conditions(
        &img,
        &[],
        SYDNEY_WINTER_MORNING,
        Some(SYDNEY),
        Some(camera(sun.azimuth_deg + 10.0)),
        &p,
    );
    assert_eq!(facing.sun_in_view, Some(true));
    let rel = facing.sun_azimuth_relative_deg.expect("sun and camera");
    assert!((rel + 10.0).abs() < 1e-9, "{rel}");
    assert_eq!(facing.suggested, SuggestedCondition::DirectSunlight);

    // Driving away from it: the sun is behind, relative azimuth near ±180°.
    let away = conditions(
        &img,
        &[],
        SYDNEY_WINTER_MORNING,
        Some(SYDNEY),
        Some(camera(sun.azimuth_deg + 180.0)),
        &p,
    );
    assert_eq!(away.sun_in_view, Some(false));
    assert!(away.sun_azimuth_relative_deg.expect("known").abs() > 179.0);
    assert_eq!(away.suggested, SuggestedCondition::GoodQuality);

    // 44° off the axis of an 80° camera: inside only thanks to the 5° margin.
    let edge = camera(sun.azimuth_deg - 44.0);
    assert!(edge.sees(sun.azimuth_deg, sun.elevation_deg, p.sun_fov_margin_deg));
    assert!(!edge.sees(sun.azimuth_deg, sun.elevation_deg, 0.0));
}

#[test]
fn a_high_summer_sun_is_above_a_level_camera_even_straight_ahead() {
    let p = ConditionParams::default();
    let (lat, lon, alt) = SYDNEY;
    let sun = sun_position(SYDNEY_SUMMER_NOON, lat, lon, alt).expect("valid place");
    assert!(sun.elevation_deg > 60.0, "{sun:?}");
    let c = conditions(
        &grey(40, 30, 120),
        &[],
        SYDNEY_SUMMER_NOON,
        Some(SYDNEY),
        Some(camera(sun.azimuth_deg)),
        &p,
    );
    assert_eq!(c.sun_in_view, Some(false));
    assert_eq!(c.suggested, SuggestedCondition::GoodQuality);
}

#[test]
fn params_round_trip_through_toml_and_reject_unknown_keys() {
    let p = ConditionParams::default();
    let text = toml::to_string(&p).expect("serialisable");
    let back: ConditionParams = toml::from_str(&text).expect("parses");
    assert_eq!(back, p);
    let partial: ConditionParams = toml::from_str("over_exposed_luma = 240.0").expect("parses");
    assert!((partial.over_exposed_luma - 240.0).abs() < 1e-12);
    assert_eq!(partial.min_shadow_samples, p.min_shadow_samples);
    let e = toml::from_str::<ConditionParams>("over_exposed = 1.0").expect_err("unknown field");
    assert!(
        e.to_string().contains("unknown field `over_exposed`"),
        "{e}"
    );
}

/// Every `step`-th pixel of `img` as a shade sample, shaded where `shaded` says.
fn samples(img: &RgbImage, step: usize, shaded: impl Fn(u32, u32) -> bool) -> Vec<ShadeSample> {
    all_pixels(img)
        .into_iter()
        .step_by(step)
        .map(|(u, v)| ShadeSample {
            u,
            v,
            shaded: shaded(u, v),
        })
        .collect()
}

/// A uniform road (luma ~125 ± 8) the spread calls `none`, and what the lidar geometry adds.
#[test]
fn a_road_the_geometry_puts_wholly_in_shade_is_full() {
    let (w, h) = (100, 60);
    let mut uniform = RgbImage::new(w, h);
    for (u, v, px) in uniform.enumerate_pixels_mut() {
        *px = Rgb([117 + ((u * 7 + v * 13) % 17) as u8; 3]);
    }
    let road = all_pixels(&uniform);
    let p = ConditionParams::default();
    let class = |shade: Option<&[ShadeSample]>| {
        conditions_with_shade(
            &uniform,
            &road,
            shade,
            SYDNEY_WINTER_MORNING,
            None,
            None,
            &p,
        )
    };
    // Without the geometry: the spread's class.
    assert_eq!(class(None).shadow_class, Some(ShadowClass::None));
    // 90 % of the samples in shade.
    let most = samples(&uniform, 30, |u, _| u >= 10);
    let c = class(Some(&most));
    let r = c.road_shade.expect("shade measured");
    assert_eq!(r.samples, most.len());
    assert!((r.shaded_share - 0.9).abs() < 0.02, "{r:?}");
    assert_eq!(c.shadow_class, Some(ShadowClass::Full));
    // All in sun: the spread's class.
    let lit = samples(&uniform, 30, |_, _| false);
    assert_eq!(class(Some(&lit)).shadow_class, Some(ShadowClass::None));
    // 60 % in shade and the rest as dark as the shade (the image's contrast ~1): the lidar
    // missed what shades the rest.
    let half = samples(&uniform, 30, |u, _| u >= 40);
    let c = class(Some(&half));
    let contrast = c.road_shade.and_then(|r| r.sun_contrast).expect("contrast");
    assert!((contrast - 1.0).abs() < 0.1, "{contrast}");
    assert_eq!(c.shadow_class, Some(ShadowClass::Full));
    // Too few samples: the spread's class.
    assert_eq!(
        class(Some(&most[..p.min_shade_samples - 1])).shadow_class,
        Some(ShadowClass::None)
    );
}

/// A road 60 % in shade whose sunlit part is brighter (luma ~100 against ~70): the shade is
/// partial, the class the spread's (`moderate`: 30 levels apart), not `full`.
#[test]
fn a_road_partly_in_sun_is_not_full() {
    let (w, h) = (100, 60);
    let mut road_img = RgbImage::new(w, h);
    for (u, v, px) in road_img.enumerate_pixels_mut() {
        let noise = ((u * 7 + v * 13) % 5) as u8;
        *px = Rgb([if u >= 40 { 68 + noise } else { 98 + noise }; 3]);
    }
    let road = all_pixels(&road_img);
    let half = samples(&road_img, 30, |u, _| u >= 40);
    let c = conditions_with_shade(
        &road_img,
        &road,
        Some(&half),
        SYDNEY_WINTER_MORNING,
        None,
        None,
        &ConditionParams::default(),
    );
    let r = c.road_shade.expect("shade measured");
    assert!((r.shaded_share - 0.6).abs() < 0.05, "{r:?}");
    assert!(r.sun_contrast.expect("contrast") > 1.3, "{r:?}");
    assert_eq!(c.shadow_class, Some(ShadowClass::Moderate));
}
