//! Upserts, retrieval, files and concurrent updates of the knowledge base.

use super::*;

fn score(s: f64) -> UnitScore {
    UnitScore {
        s1: s,
        s2: s,
        s3: s,
        s4: s,
        score: s,
        tier: Tier::of(s),
    }
}

fn origin(it: u32) -> Origin {
    Origin {
        run: "r".into(),
        iteration: it,
        candidate: None,
        at: 100 + u64::from(it),
    }
}

fn finding<'a>(name: &'a str, snippet: &'a str, s: &'a UnitScore, it: u32) -> Finding<'a> {
    Finding {
        name,
        task: "cart-pole",
        snippet,
        expr: "e",
        score: s,
        origin: origin(it),
    }
}

#[test]
fn same_code_found_again_updates_the_running_mean() {
    let mut kb = KnowledgeBase::default();
    let (a, b) = (score(0.6), score(0.9));
    let h1 = kb.upsert(&finding(
        "upright",
        "fn upright(o: &Obs) -> f32 {\n    o.x // tall\n}",
        &a,
        1,
    ));
    let h2 = kb.upsert(&finding(
        "stand_tall",
        "fn stand_tall(o:&Obs)->f32{ o.x }",
        &b,
        2,
    ));
    assert_eq!(
        h1, h2,
        "whitespace, comments and the unit's name do not matter"
    );
    assert_eq!(kb.len(), 1);
    let r = &kb.records[0];
    assert!((r.mean.score - 0.75).abs() < 1e-12);
    assert_eq!(r.reuse_count, 1);
    assert_eq!(r.name, "upright");
    assert_eq!(r.first_found.iteration, 1);
    assert_eq!(r.last_found.iteration, 2);
    assert_eq!(r.last.score, 0.9);
}

#[test]
fn different_code_or_task_is_a_new_record() {
    let mut kb = KnowledgeBase::default();
    let s = score(0.5);
    kb.upsert(&finding("a", "fn a(o: &Obs) -> f32 { o.x }", &s, 1));
    kb.upsert(&finding("a", "fn a(o: &Obs) -> f32 { o.y }", &s, 1));
    let mut other = finding("a", "fn a(o: &Obs) -> f32 { o.x }", &s, 1);
    other.task = "ball-balance";
    kb.upsert(&other);
    assert_eq!(kb.len(), 3);
}

#[test]
fn top_k_by_task_and_across_tasks() {
    let mut kb = KnowledgeBase::default();
    let scores: Vec<UnitScore> = [0.2, 0.9, 0.5, 0.9, 0.7]
        .iter()
        .map(|&s| score(s))
        .collect();
    let snippets: Vec<String> = (0..5)
        .map(|i| format!("fn u(o: &Obs) -> f32 {{ {i}.0 }}"))
        .collect();
    for (i, s) in scores.iter().enumerate() {
        let mut f = finding("u", &snippets[i], s, i as u32);
        if i == 4 {
            f.task = "quadcopter";
        }
        kb.upsert(&f);
    }
    let top: Vec<f64> = kb
        .top_k(Some("cart-pole"), 3)
        .iter()
        .map(|r| r.mean.score)
        .collect();
    assert_eq!(top, vec![0.9, 0.9, 0.5]);
    assert_eq!(
        kb.top_k(Some("cart-pole"), 3)[0].first_found.iteration,
        1,
        "ties go to the earlier finding"
    );
    let all: Vec<f64> = kb.top_k(None, 3).iter().map(|r| r.mean.score).collect();
    assert_eq!(all, vec![0.9, 0.9, 0.7]);
    assert_eq!(kb.top_k(Some("cart-pole"), 10).len(), 4);
    let hashes: Vec<String> = kb.top_k(None, 2).iter().map(|r| r.hash.clone()).collect();
    kb.mark_used(&hashes);
    assert_eq!(kb.records.iter().map(|r| r.prompt_uses).sum::<u32>(), 2);
    assert_eq!(kb.prune(0.6, Some("cart-pole")), 2);
    assert_eq!(kb.len(), 3);
}

#[test]
fn top_k_distinct_shows_one_record_per_name() {
    let mut kb = KnowledgeBase::default();
    for (name, snip, sc) in [
        ("a", "1.0", 0.9),
        ("a", "2.0", 0.85),
        ("a_2", "3.0", 0.8),
        ("b", "4.0", 0.5),
    ] {
        let s = score(sc);
        kb.upsert(&finding(name, snip, &s, 1));
    }
    let names: Vec<&str> = kb
        .top_k_distinct(Some("cart-pole"), 3)
        .iter()
        .map(|r| r.name.as_str())
        .collect();
    assert_eq!(names, vec!["a", "b"]);
    assert_eq!(kb.top_k(Some("cart-pole"), 3).len(), 3);
}

#[test]
fn malformed_and_newer_files_are_refused_and_left_alone() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("kb.json");
    std::fs::write(&p, "{ not json").unwrap();
    assert!(matches!(update(&p, |_| ()), Err(KbError::Malformed { .. })));
    assert_eq!(std::fs::read_to_string(&p).unwrap(), "{ not json");
    std::fs::write(&p, r#"{"version": 7, "records": []}"#).unwrap();
    let e = update(&p, |_| ()).unwrap_err();
    assert!(matches!(e, KbError::NewerVersion { found: 7, .. }), "{e}");
    assert!(e.to_string().contains("upgrade"), "{e}");
    assert_eq!(
        std::fs::read_to_string(&p).unwrap(),
        r#"{"version": 7, "records": []}"#
    );
}

#[test]
fn concurrent_locked_updates_lose_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("kb.json");
    std::thread::scope(|sc| {
        for t in 0..4 {
            let p = &p;
            sc.spawn(move || {
                for i in 0..25 {
                    let s = score(0.5);
                    let snippet = format!("fn u(o: &Obs) -> f32 {{ {t}.{i} }}");
                    update(p, |kb| kb.upsert(&finding("u", &snippet, &s, 0))).unwrap();
                }
            });
        }
    });
    assert_eq!(
        KnowledgeBase::load(&p).unwrap().len(),
        100,
        "every update must survive"
    );
    assert!(
        !dir.path().read_dir().unwrap().any(|e| e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .contains(".tmp")),
        "no temp files left"
    );
}

#[test]
fn round_trips_through_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("sub/kb.json");
    let s = score(0.8);
    update(&p, |kb| {
        kb.upsert(&finding("a", "fn a(o: &Obs) -> f32 { 1.0 }", &s, 0))
    })
    .unwrap();
    let kb = KnowledgeBase::load(&p).unwrap();
    assert_eq!(kb.len(), 1);
    assert_eq!(kb.records[0].tier(), Tier::Core);
    assert!(kb.get(&kb.records[0].hash[..8]).is_some());
    assert!(kb.get("a").is_some());
}

#[test]
fn merge_combines_counts_and_means() {
    let (a, b) = (score(0.4), score(0.8));
    let mut x = KnowledgeBase::default();
    x.upsert(&finding("u", "fn u(o: &Obs) -> f32 { 1.0 }", &a, 5));
    let mut y = KnowledgeBase::default();
    y.upsert(&finding("u", "fn u(o: &Obs) -> f32 { 1.0 }", &b, 2));
    y.upsert(&finding("v", "fn v(o: &Obs) -> f32 { 2.0 }", &b, 2));
    assert_eq!(x.merge(&y), (1, 1));
    let r = x.get(&x.records[0].hash.clone()).unwrap();
    assert!((r.mean.score - 0.6).abs() < 1e-12);
    assert_eq!(r.reuse_count, 1);
    assert_eq!(r.first_found.iteration, 2, "the earlier finding is kept");
}

#[test]
fn replace_ident_respects_boundaries() {
    assert_eq!(replace_ident("a_b a b_a a", "a", "X"), "a_b X b_a X");
    assert_eq!(
        replace_ident("fn up(o)->f32{up_x+up}", "up", "U"),
        "fn U(o)->f32{up_x+U}"
    );
    assert_eq!(replace_ident("a_bb b", "b", "X"), "a_bb X");
}
