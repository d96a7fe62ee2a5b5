//! The hover check of the navigation layer (docs/nav.md, "Hover on the estimate"): the live
//! vehicle held at 10 m for 30 s on the truth and on the estimate, for each height reference and
//! a few sensor seeds, printed as a table.
//!
//! `cargo run --release --example nav_hover [--gps H V S TP TV] [SEED ...]` (default seeds 1 2
//! 3; `--gps` sets `SIM_GPS_NOISE_H`, `SIM_GPS_NOISE_V` (m), `SIM_GPS_NOISE_S` (m/s) and the
//! correlation times `SIM_GPS_NOISE_TP`, `SIM_GPS_NOISE_TV` (s; 0 is white noise)).

use chadc_sitl::nav::NavSource;
use chadc_sitl::runner::nav_hover::{HoverSpec, measure};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut seeds: Vec<i32> = Vec::new();
    let mut gps_noise = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--gps" {
            let mut n = [0.0; 5];
            for x in n.iter_mut() {
                let s = args.next().ok_or("--gps takes five numbers: H V S TP TV")?;
                *x = s.parse().map_err(|e| format!("--gps {s:?}: {e}"))?;
            }
            gps_noise = Some(n);
        } else {
            seeds.push(a.parse().map_err(|e| format!("seed {a:?}: {e}"))?);
        }
    }
    if seeds.is_empty() {
        seeds = vec![1, 2, 3];
    }
    println!(
        "| seed | nav | EKF2_HGT_REF | horizontal max / rms (m) | vertical max / rms (m) | estimation error horizontal max / rms (m) | vertical max / rms (m) | takeoff (s) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for &seed in &seeds {
        for (nav, hgt_ref) in [
            (NavSource::Truth, 1),
            (NavSource::Estimated, 1),
            (NavSource::Estimated, 0),
        ] {
            let d = measure(&HoverSpec {
                gps_noise,
                ..HoverSpec::standard(nav, hgt_ref, seed)
            })?;
            println!(
                "| {seed} | {} | {hgt_ref} | {:.3} / {:.3} | {:.3} / {:.3} | {:.3} / {:.3} | {:.3} / {:.3} | {:.2} |",
                nav.name(),
                d.horiz_max_m,
                d.horiz_rms_m,
                d.vert_max_m,
                d.vert_rms_m,
                d.est_horiz_max_m,
                d.est_horiz_rms_m,
                d.est_vert_max_m,
                d.est_vert_rms_m,
                d.takeoff_s
            );
        }
    }
    Ok(())
}
