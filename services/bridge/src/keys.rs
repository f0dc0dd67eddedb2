//! Names on both sides of the bridge: Zenoh key expressions, station names and the iceoryx2 port
//! names that mark a port as the bridge's.
//!
//! A sample of topic `t` of snake `n` published at station `s` travels as `srs/<s>/<n>/<t>`; the
//! station's liveliness token is `srs/<s>`. On the host, a bridge's publisher is named
//! `bridge:in:<remote station>` and its subscriber `bridge:out:<own station>`, so any tool (and
//! any other bridge) can tell a bridged port from a local one by its name alone.

use srs_msgs::Topic;

/// Longest station name: `bridge:in:` plus the name must fit an iceoryx2 port name (64 bytes).
pub const MAX_STATION_LEN: usize = 32;
/// Liveliness tokens of every station: `srs/<station>`.
pub const STATION_TOKENS: &str = "srs/*";

const IN_PORT: &str = "bridge:in:";
const OUT_PORT: &str = "bridge:out:";

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum KeyError {
    #[error(
        "station name {0:?}: must be 1 to {MAX_STATION_LEN} ASCII letters, digits, `-` or `_` (it is a chunk of Zenoh key expressions)"
    )]
    BadStation(String),
    #[error("key expression {0:?} is not srs/<station>/<snake>/<topic>")]
    Malformed(String),
    #[error("key expression {key:?}: {reason}")]
    Part { key: String, reason: String },
}

/// Checks a station name; `*` (any station) is not a name.
pub fn validate_station(name: &str) -> Result<(), KeyError> {
    let ok = !name.is_empty()
        && name.len() <= MAX_STATION_LEN
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_');
    if ok {
        Ok(())
    } else {
        Err(KeyError::BadStation(name.to_owned()))
    }
}

/// A host name made into a station name (invalid characters become `-`, cut to the limit).
pub fn station_from_hostname(host: &str) -> Option<String> {
    let first = host.split('.').next().unwrap_or("");
    let s: String = first
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .take(MAX_STATION_LEN)
        .collect();
    validate_station(&s).ok().map(|()| s)
}

/// `srs/<station>/<snake>/<topic>`; `station` may be `*`.
pub fn data_key(station: &str, snake: u16, topic: Topic) -> String {
    format!("srs/{station}/{snake}/{}", topic.as_str())
}

/// `srs/<station>`: the liveliness token of a station.
pub fn station_token(station: &str) -> String {
    format!("srs/{station}")
}

/// The station of a liveliness token key, if it is one.
pub fn station_of_token(key: &str) -> Option<&str> {
    let rest = key.strip_prefix("srs/")?;
    validate_station(rest).ok().map(|()| rest)
}

/// The parts of a concrete data key.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DataKey<'a> {
    pub station: &'a str,
    pub snake: u16,
    pub topic: Topic,
}

pub fn parse_data_key(key: &str) -> Result<DataKey<'_>, KeyError> {
    let parts: Vec<&str> = key.split('/').collect();
    let ["srs", station, snake, topic] = parts.as_slice() else {
        return Err(KeyError::Malformed(key.to_owned()));
    };
    let part = |reason: String| KeyError::Part {
        key: key.to_owned(),
        reason,
    };
    validate_station(station).map_err(|e| part(e.to_string()))?;
    let snake = snake
        .parse::<u16>()
        .map_err(|_| part(format!("snake {snake:?} is not a number 0..=65535")))?;
    let topic = topic.parse::<Topic>().map_err(|e| part(e.to_string()))?;
    Ok(DataKey {
        station,
        snake,
        topic,
    })
}

/// Which way a bridge port carries samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Zenoh → iceoryx2: the port publishes what a remote station sent.
    In,
    /// iceoryx2 → Zenoh: the port subscribes to what goes out.
    Out,
}

/// Port name of the bridge's publisher of samples from `remote`.
pub fn in_port_name(remote: &str) -> String {
    format!("{IN_PORT}{remote}")
}

/// Port name of the bridge's subscriber of samples that leave as station `own`.
pub fn out_port_name(own: &str) -> String {
    format!("{OUT_PORT}{own}")
}

/// Whether an iceoryx2 port name is a bridge's, and which way and station.
pub fn parse_port_name(name: &str) -> Option<(Direction, &str)> {
    if let Some(s) = name.strip_prefix(IN_PORT) {
        Some((Direction::In, s))
    } else {
        name.strip_prefix(OUT_PORT).map(|s| (Direction::Out, s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_round_trip() {
        let k = data_key("lab-2", 7, Topic::PlanRequest);
        assert_eq!(k, "srs/lab-2/7/plan_request");
        let p = parse_data_key(&k).unwrap();
        assert_eq!(
            p,
            DataKey {
                station: "lab-2",
                snake: 7,
                topic: Topic::PlanRequest
            }
        );
        assert_eq!(data_key("*", 0, Topic::State), "srs/*/0/state");
        assert_eq!(station_of_token(&station_token("b")), Some("b"));
        assert_eq!(station_of_token("srs/b/0/state"), None);
    }

    #[test]
    fn bad_keys_say_which_part() {
        for (key, want) in [
            ("srs/a/0", "not srs/<station>/<snake>/<topic>"),
            ("srs/a/x/state", "snake \"x\""),
            ("srs/a/0/stat", "unknown topic \"stat\""),
            ("srs/a b/0/state", "station name \"a b\""),
            ("ros/a/0/state", "not srs/"),
        ] {
            let e = parse_data_key(key).unwrap_err().to_string();
            assert!(e.contains(want), "{key}: {e}");
        }
    }

    #[test]
    fn station_names() {
        assert!(validate_station("a").is_ok());
        assert!(validate_station(&"x".repeat(MAX_STATION_LEN)).is_ok());
        for bad in ["", "*", "a/b", "a.b", "ä", &"x".repeat(MAX_STATION_LEN + 1)] {
            assert!(validate_station(bad).is_err(), "{bad:?}");
        }
        assert_eq!(
            station_from_hostname("lab.example.org").as_deref(),
            Some("lab")
        );
        assert_eq!(station_from_hostname("my host").as_deref(), Some("my-host"));
        assert_eq!(station_from_hostname(""), None);
    }

    #[test]
    fn port_names_fit_and_parse() {
        let long = "x".repeat(MAX_STATION_LEN);
        assert!(in_port_name(&long).len() <= 64);
        assert!(out_port_name(&long).len() <= 64);
        assert_eq!(
            parse_port_name(&in_port_name("b")),
            Some((Direction::In, "b"))
        );
        assert_eq!(
            parse_port_name(&out_port_name("a")),
            Some((Direction::Out, "a"))
        );
        assert_eq!(parse_port_name("tracker"), None);
        assert_eq!(parse_port_name(""), None);
    }
}
