use super::*;

/// The sim pipeline's loop: link → telemetry → sensing → state → controller → command.
const LOOP: &str = r#"
name = "g"
external = ["steering"]
[[role]]
name = "link"
binary = "srs-sim"
publishes = ["telemetry", "mocap"]
subscribes = ["command"]
[[role]]
name = "sensing"
binary = "srs-sensing"
publishes = ["state"]
subscribes = ["telemetry", "mocap"]
depends_on = ["link"]
[[role]]
name = "controller"
binary = "srs-ilc"
publishes = ["command"]
subscribes = ["state", "steering", "command"]
depends_on = ["sensing"]
[role.alternatives.pid]
binary = "srs-pid"
"#;

fn err(text: &str) -> String {
    Pipeline::parse(text).unwrap_err().to_string()
}

#[test]
fn a_declared_graph_answers_who_produces_what() {
    let p = Pipeline::parse(LOOP).unwrap();
    assert!(p.declares_graph());
    assert_eq!(p.producer_of(Topic::State).unwrap().name, "sensing");
    assert_eq!(p.producer_of(Topic::Command).unwrap().name, "controller");
    assert!(p.producer_of(Topic::Steering).is_none());
    assert!(p.is_external(Topic::Steering));
    let subs: Vec<&str> = p
        .subscribers_of(Topic::Command)
        .iter()
        .map(|r| r.name.as_str())
        .collect();
    assert_eq!(subs, ["link", "controller"]);
    // Snake 4's state is not the pipeline snake's; every snake's is.
    let four = TopicRef::parse("srs/4/state", Snake::Pipeline).unwrap();
    assert!(p.producer_of(four).is_none());
    let every = TopicRef::parse("srs/*/state", Snake::Pipeline).unwrap();
    assert_eq!(p.producer_of(every).unwrap().name, "sensing");
    let external: Vec<_> = p.edges().into_iter().filter(|e| e.from.is_none()).collect();
    assert_eq!(external.len(), 1);
    assert_eq!(external[0].topic.to_string(), "steering");
    assert_eq!(p.topics().len(), 5);
    // The alternative inherits the role's topics.
    let pid = p.roles[2].with_implementation("pid").unwrap();
    assert_eq!(pid.publishes(), p.roles[2].publishes());
}

#[test]
fn a_pipeline_without_declarations_is_unchecked() {
    let bare = LOOP
        .lines()
        .filter(|l| !l.starts_with("publishes") && !l.starts_with("subscribes"))
        .filter(|l| !l.starts_with("external"))
        .collect::<Vec<_>>()
        .join("\n");
    let p = Pipeline::parse(&bare).unwrap();
    assert!(!p.declares_graph());
    assert!(p.producer_of(Topic::State).is_none());
    let e = err(&format!("external = [\"path\"]\n{bare}"));
    assert!(
        e.contains("topic path") && e.contains("no role declares"),
        "{e}"
    );
}

#[test]
fn an_unproduced_subscription_names_role_and_topic() {
    let e = err(&LOOP.replace("external = [\"steering\"]\n", ""));
    assert!(
        e.contains("role \"controller\"") && e.contains("topic steering"),
        "{e}"
    );
    assert!(
        e.contains("no role publishes") && e.contains("external"),
        "{e}"
    );
}

#[test]
fn a_topic_has_one_producer() {
    let e = err(&LOOP.replace(
        "publishes = [\"state\"]",
        "publishes = [\"state\", \"telemetry\"]",
    ));
    assert!(
        e.contains("role \"sensing\"") && e.contains("topic telemetry"),
        "{e}"
    );
    assert!(e.contains("\"link\" and \"sensing\""), "{e}");
    // Every snake's telemetry overlaps the pipeline snake's.
    let e = err(&LOOP.replace(
        "publishes = [\"state\"]",
        "publishes = [\"state\", \"srs/*/telemetry\"]",
    ));
    assert!(e.contains("topic srs/*/telemetry"), "{e}");
    // Another snake's does not.
    Pipeline::parse(&LOOP.replace(
        "publishes = [\"state\"]",
        "publishes = [\"state\", \"srs/7/telemetry\"]",
    ))
    .unwrap();
}

#[test]
fn a_loop_closes_only_through_a_history_topic() {
    // The controller reads its own commands back and the link answers them: allowed.
    Pipeline::parse(LOOP).unwrap();
    // State fed back into the link has no history: refused, the loop named.
    let e = err(&LOOP.replace(
        "subscribes = [\"command\"]",
        "subscribes = [\"command\", \"state\"]",
    ));
    assert!(e.contains("loop without a history topic"), "{e}");
    assert!(e.contains("link -telemetry-> sensing -state-> link"), "{e}");
    assert!(
        e.contains("role \"link\"") && e.contains("topic telemetry"),
        "{e}"
    );
    assert!(is_history(Topic::Command) && !is_history(Topic::State));
    // Watched only (a tap), the state closes no loop, but still needs its producer.
    Pipeline::parse(&LOOP.replace(
        "subscribes = [\"command\"]",
        "subscribes = [\"command\"]\ntaps = [\"srs/*/state\"]",
    ))
    .unwrap();
    let e = err(&LOOP.replace(
        "subscribes = [\"command\"]",
        "subscribes = [\"command\"]\ntaps = [\"path\"]",
    ));
    assert!(
        e.contains("role \"link\"") && e.contains("topic path"),
        "{e}"
    );
}

#[test]
fn every_shipped_pipeline_declares_a_valid_graph() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../pipelines");
    let mut n = 0;
    for f in std::fs::read_dir(&dir).unwrap() {
        let f = f.unwrap().path();
        if f.extension().is_some_and(|e| e == "toml") {
            let p = Pipeline::load(&f).unwrap_or_else(|e| panic!("{e}"));
            assert!(p.declares_graph(), "{}", f.display());
            n += 1;
        }
    }
    assert!(n >= 10, "{n} pipelines in {}", dir.display());
}

#[test]
fn alternatives_declare_the_same_topics() {
    let same = LOOP.replace(
        "binary = \"srs-pid\"",
        "binary = \"srs-pid\"\nsubscribes = [\"steering\", \"state\", \"command\"]",
    );
    Pipeline::parse(&same).unwrap();
    let other = LOOP.replace(
        "binary = \"srs-pid\"",
        "binary = \"srs-pid\"\npublishes = [\"steering\"]",
    );
    let e = err(&other);
    assert!(
        e.contains("role \"controller\"") && e.contains("alternative \"pid\""),
        "{e}"
    );
    assert!(
        e.contains("topic command") || e.contains("topic steering"),
        "{e}"
    );
}

#[test]
fn bad_declarations_name_role_and_topic() {
    let e = err(&LOOP.replace("[\"state\"]", "[\"stat\"]"));
    assert!(
        e.contains("role \"sensing\"") && e.contains("topic stat") && e.contains("unknown"),
        "{e}"
    );
    let e = err(&LOOP.replace("[\"state\"]", "[\"heartbeat\"]"));
    assert!(e.contains("every role publishes heartbeats"), "{e}");
    let e = err(&LOOP.replace("[\"state\"]", "[\"srs/x/state\"]"));
    assert!(e.contains("bad snake"), "{e}");
    let e = err(&LOOP.replace("external = [\"steering\"]", "external = [\"steer\"]"));
    assert!(e.contains("topic steer") && e.contains("external"), "{e}");
    // One role without declarations among roles with them.
    let e = err(&LOOP.replace(
        "publishes = [\"state\"]\nsubscribes = [\"telemetry\", \"mocap\"]\n",
        "",
    ));
    assert!(
        e.contains("role \"sensing\"") && e.contains("declares no"),
        "{e}"
    );
}

#[test]
fn load_errors_name_the_file() {
    let dir = std::env::temp_dir().join(format!("srs-graph-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("bad.toml");
    std::fs::write(&f, LOOP.replace("external = [\"steering\"]\n", "")).unwrap();
    let e = Pipeline::load(&f).unwrap_err().to_string();
    assert!(e.contains(&f.display().to_string()), "{e}");
    assert!(
        e.contains("role \"controller\"") && e.contains("topic steering"),
        "{e}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The load test's station chain repeats every role but the link per snake k (`snake = k`,
/// `<role>-<k>`): with the declarations copied as they are, the result is valid, one producer
/// per snake's topic.
#[test]
fn a_chain_repeated_per_snake_keeps_a_valid_graph() {
    let file =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../pipelines/loadtest-station.toml");
    let t = Pipeline::load(&file).unwrap();
    let mut text = format!("name = \"lt-3\"\n{}", t.external_toml());
    for r in &t.roles {
        let copies: Vec<Option<u16>> = if r.name == "link" {
            vec![None]
        } else {
            (0..3).map(Some).collect()
        };
        for k in copies {
            let name = k.map_or(r.name.clone(), |k| format!("{}-{k}", r.name));
            text.push_str(&format!(
                "[[role]]\nname = {name:?}\nbinary = {:?}\n{}",
                r.binary,
                r.graph_toml()
            ));
            if let Some(k) = k {
                text.push_str(&format!("snake = {k}\n"));
            }
        }
    }
    let p = Pipeline::parse(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
    let state1 = TopicRef::parse("srs/1/state", Snake::Pipeline).unwrap();
    assert_eq!(p.producer_of(state1).unwrap().name, "sensing-1");
    let subs: Vec<&str> = p
        .subscribers_of(state1)
        .iter()
        .map(|r| r.name.as_str())
        .collect();
    assert_eq!(subs, ["link", "controller-1"]);
    assert!(p.roles[0].graph_toml().contains("taps = [\"srs/*/state\"]"));
}

fn names(v: &[TopicName]) -> Vec<String> {
    v.iter().map(TopicName::service_name).collect()
}

#[test]
fn the_services_of_a_pipeline_are_its_topics_for_its_snakes_and_the_heartbeat() {
    let p = Pipeline::parse(LOOP).unwrap();
    assert_eq!(
        names(&p.services(2)),
        [
            "srs/2/telemetry",
            "srs/2/mocap",
            "srs/2/state",
            "srs/2/steering",
            "srs/2/command",
            "srs/heartbeat"
        ]
    );
    // `srs/*/…` means each snake a role serves; a fixed snake is that one alone.
    let many = r#"
name = "m"
external = ["srs/*/steering"]
[[role]]
name = "link"
binary = "srs-loadgen"
publishes = ["srs/*/telemetry"]
subscribes = ["srs/7/command"]
[[role]]
name = "sensing-3"
binary = "srs-sensing"
snake = 3
publishes = ["state"]
subscribes = ["telemetry"]
[[role]]
name = "controller"
binary = "srs-pid"
publishes = ["srs/7/command"]
subscribes = ["srs/3/state", "srs/*/steering"]
"#;
    let p = Pipeline::parse(many).unwrap();
    assert_eq!(p.snakes(0).into_iter().collect::<Vec<_>>(), [0, 3]);
    assert_eq!(
        names(&p.services(0)),
        [
            "srs/0/telemetry",
            "srs/3/telemetry",
            "srs/3/state",
            "srs/0/steering",
            "srs/3/steering",
            "srs/7/command",
            "srs/heartbeat"
        ]
    );
    assert_eq!(p.owned_services(0), p.services(0));
    // Roles that publish other payloads under the topics' names create their own services.
    let theirs = format!("{many}[supervision]\ncreate_services = false\n");
    assert_eq!(
        names(&Pipeline::parse(&theirs).unwrap().owned_services(0)),
        ["srs/heartbeat"]
    );
    // A file without a graph has the heartbeat alone.
    let bare = "name = \"b\"\n[[role]]\nname = \"link\"\nbinary = \"srs-sim\"\n";
    assert_eq!(
        names(&Pipeline::parse(bare).unwrap().services(0)),
        ["srs/heartbeat"]
    );
}
