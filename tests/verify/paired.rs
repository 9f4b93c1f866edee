//! Paired sweeps (`paired`): common random numbers and the run-by-run comparison.

use crowdspec::sim::sample_scene;
use crowdspec::verify::paired::{PairedError, compare};
use crowdspec::verify::stats::mcnemar_exact;
use crowdspec::verify::{CheckOptions, CheckOutput, check};

use super::doubles::prepared;

fn paired(name: &str, key: Option<&str>, caution_m: f64) -> crowdspec::verify::Prepared {
    let mut p = prepared(name, 40, 11, caution_m);
    p.plan.runs.paired = key.map(str::to_string);
    p
}

#[test]
fn paired_plans_draw_the_same_scenes_and_unpaired_ones_do_not() {
    let a = paired("x[planner=a]", Some("grp"), 0.8);
    let b = paired("y", Some("grp"), 0.2);
    let c = paired("x[planner=b]", None, 0.2);
    for run in 0..10 {
        let sa = sample_scene(&a.plan, &a.replay, run).expect("samples");
        let sb = sample_scene(&b.plan, &b.replay, run).expect("samples");
        let sc = sample_scene(&c.plan, &c.replay, run).expect("samples");
        assert_eq!(sa, sb, "run {run}: same key, same scene");
        assert_ne!(sa, sc, "run {run}: unpaired members have their own streams");
    }
}

#[test]
fn compare_counts_discordant_runs_and_gives_the_exact_mcnemar_p() {
    // the cautious planner brakes for pedestrians, the careless one collides more
    let ps = [
        paired("careful", Some("g"), 0.8),
        paired("careless", Some("g"), 0.0),
    ];
    let CheckOutput::Complete(r) = check(&ps, &CheckOptions::default()).expect("checks") else {
        panic!("complete result expected")
    };
    let rows = compare(&r, None, 0.95).expect("paired");
    assert_eq!(rows.len(), 1);
    let row = &rows[0];
    assert_eq!(
        (row.baseline.as_str(), row.member.as_str()),
        ("careful", "careless")
    );
    assert_eq!(row.pairs, 40);
    let (b, m) = (&r.scenarios[0], &r.scenarios[1]);
    let only = |x: &[u32], y: &[u32]| x.iter().filter(|i| !y.contains(i)).count() as u64;
    let coll = &row.events[0];
    assert_eq!(coll.event, "collision");
    assert_eq!(coll.baseline.k, b.collision_runs.len() as u64);
    assert_eq!(coll.member.k, m.collision_runs.len() as u64);
    assert_eq!(
        coll.baseline_only,
        only(&b.collision_runs, &m.collision_runs)
    );
    assert_eq!(coll.member_only, only(&m.collision_runs, &b.collision_runs));
    assert!(
        coll.member.k > coll.baseline.k,
        "the careless planner collides more: {coll:?}"
    );
    assert_eq!(
        coll.p_value,
        mcnemar_exact(coll.baseline_only, coll.member_only)
    );
    let succ = &row.events[2];
    assert_eq!(succ.member.k, m.unsuccessful_runs.len() as u64);
    // a known answer of the test itself: 0 against 5 discordant runs, p = 2 / 2^5
    assert!((mcnemar_exact(0, 5) - 0.0625).abs() < 1e-12);
    assert!(matches!(
        compare(&r, Some("nobody"), 0.95),
        Err(PairedError::UnknownBaseline(_))
    ));
}
