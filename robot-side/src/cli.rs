//! What the command line of every robot side's binary shares: the `main` around its `run`
//! (logging to stderr, the error and the exit code) and the parsers of its common arguments.

use std::fmt::Display;
use std::net::SocketAddr;
use std::process::ExitCode;

/// The `main` of a robot side's binary: logs to stderr (`RUST_LOG`, else `default_filter`),
/// runs `run`, and reports its error as `name: error: …` (with its causes) and a failing exit
/// code.
pub fn main<E: Display>(
    name: &str,
    default_filter: &str,
    run: impl FnOnce() -> Result<(), E>,
) -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter)),
        )
        .with_writer(std::io::stderr)
        // Colours only for a terminal: a launcher's log file gets plain text.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// A positive, finite number of seconds.
pub fn positive_seconds(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("expected a positive number of seconds, got {s:?}")),
    }
}

/// `LOCAL,PEER`: the two UDP addresses of a CAN-over-UDP link (cannelloni).
pub fn udp_pair(s: &str) -> Result<(SocketAddr, SocketAddr), String> {
    let (a, b) = s.split_once(',').ok_or_else(|| {
        format!("expected LOCAL,PEER (e.g. 127.0.0.1:20000,127.0.0.1:20001), got {s:?}")
    })?;
    let parse = |x: &str| {
        x.trim()
            .parse::<SocketAddr>()
            .map_err(|e| format!("{x:?} is not an address:port ({e})"))
    };
    Ok((parse(a)?, parse(b)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn common_arguments_parse_or_name_the_problem() {
        assert_eq!(positive_seconds("2.5"), Ok(2.5));
        for bad in ["0", "-1", "nan", "inf", "x"] {
            assert!(positive_seconds(bad).is_err(), "{bad}");
        }
        let (a, b) = udp_pair("127.0.0.1:1, 127.0.0.1:2").expect("parses");
        assert_eq!((a.port(), b.port()), (1, 2));
        assert!(udp_pair("127.0.0.1:1")
            .expect_err("one")
            .contains("LOCAL,PEER"));
        assert!(udp_pair("127.0.0.1:1,host")
            .expect_err("bad")
            .contains("\"host\""));
    }
}
