//! Switching the pneumatic law at run time is bumpless: with the blend the valve command moves
//! no more than in normal operation, while an instant switch (law_blend_s = 0) jumps.

use pneumatics::LawKind;

/// Largest |u_k - u_{k-1}| in the 100 cycles after a switch to VSC at t = 3 s, and in the 100
/// cycles before it.
fn steps_around_switch(blend_s: f64) -> (f64, f64) {
    let mut file = pneuma_daemon::sim::scenario("paper-prop-under50").unwrap();
    file.daemon.controller.law_blend_s = blend_s;
    let mut lp = pneuma_daemon::sim::build_loop(&file).unwrap();
    let mut last = 0.0;
    let mut before = 0.0f64;
    for k in 0..3000 {
        let u = lp.run_cycle().command.command;
        if k >= 2900 {
            before = before.max((u - last).abs());
        }
        last = u;
    }
    lp.controller_mut().set_law(LawKind::VariableStructure);
    let mut after = 0.0f64;
    for _ in 0..100 {
        let s = lp.run_cycle();
        assert_eq!(s.output.law, LawKind::VariableStructure);
        after = after.max((s.command.command - last).abs());
        last = s.command.command;
    }
    (before, after)
}

#[test]
fn law_switch_is_bumpless() {
    let (before, blended) = steps_around_switch(0.05);
    let (_, instant) = steps_around_switch(0.0);
    eprintln!(
        "max |du|: normal {before:.4}, blended switch {blended:.4}, instant switch {instant:.4}"
    );
    assert!(
        instant > 2.0 * blended,
        "instant {instant} vs blended {blended}"
    );
    assert!(
        blended <= 2.0 * before.max(1e-3),
        "blended {blended} vs normal {before}"
    );
}
