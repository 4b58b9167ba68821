//! The CLI's log output: tracing's lines on stderr, with Zenoh's misleading hint corrected.
//! Zenoh's TLS listener logs every failed incoming handshake (a client without a certificate
//! of the deployment's CA, plain TCP on the TLS port) as "... Hint: increase the system open
//! file limit.", which sends an operator after `ulimit` when the cause is the client.

use std::borrow::Cow;
use std::io::Write;

/// What zenoh-link-tls 1.10 appends to every failed accept (`unicast.rs`).
const ZENOH_HINT: &str = "Hint: increase the system open file limit.";
const CORRECTED: &str = "(an incoming TLS connection failed its handshake: most often a client \
    without a certificate of this deployment's CA or with another deployment's, or plain TCP \
    on the TLS port; Zenoh's hint about the open file limit applies only when the process has \
    run out of file descriptors)";

/// A log line with Zenoh's hint replaced.
pub fn correct_hint(line: &str) -> Cow<'_, str> {
    if line.contains(ZENOH_HINT) {
        Cow::Owned(line.replace(ZENOH_HINT, CORRECTED))
    } else {
        Cow::Borrowed(line)
    }
}

/// Stderr, through [`correct_hint`]: the fmt layer writes each event in one `write_all`.
pub struct Stderr;

impl<'a> tracing_subscriber::fmt::MakeWriter<'a> for Stderr {
    type Writer = Stderr;

    fn make_writer(&'a self) -> Self::Writer {
        Stderr
    }
}

impl Write for Stderr {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match std::str::from_utf8(buf).map(correct_hint) {
            Ok(Cow::Owned(line)) => {
                std::io::stderr().write_all(line.as_bytes())?;
                Ok(buf.len())
            }
            _ => std::io::stderr().write(buf),
        }
    }

    fn flush(&mut self) -> std::io::Result<()> {
        std::io::stderr().flush()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenohs_open_file_hint_on_a_failed_handshake_is_corrected() {
        let line = "WARN zenoh_link_tls::unicast: received corrupt message. \
                    Hint: increase the system open file limit.\n";
        let fixed = correct_hint(line);
        assert!(
            !fixed.contains("increase the system open file limit"),
            "{fixed}"
        );
        assert!(fixed.contains("handshake") && fixed.contains("received corrupt message"));
        assert!(fixed.ends_with(")\n"));
        assert!(matches!(correct_hint("any other line\n"), Cow::Borrowed(_)));
    }
}
