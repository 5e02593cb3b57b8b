//! Connection strings, as MAVProxy / mavlink-router / rust-mavlink users
//! write them: `udpin:HOST:PORT`, `udpout:HOST:PORT`, `tcpout:HOST:PORT`,
//! `serial:DEVICE:BAUD`.

use std::fmt;
use std::net::SocketAddr;
use std::str::FromStr;

/// The forms we accept, quoted in every parse error.
pub const ACCEPTED_FORMS: &str = "udpin:0.0.0.0:14540 (listen; reply to the sender), udpout:127.0.0.1:14580 (send to), tcpout:127.0.0.1:5760 (connect to), serial:/dev/ttyUSB0:921600 (device and baud)";

/// A parsed connection string.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum LinkUrl {
    /// Listen on this address; replies go to wherever the autopilot's packets come from.
    UdpIn(SocketAddr),
    /// Send to `host:port` (resolved when opened), receive on our ephemeral port.
    UdpOut(String),
    /// Connect to `host:port`, reconnecting with back-off.
    TcpOut(String),
    /// A serial device at a baud rate, reopened with back-off.
    Serial { device: String, baud: u32 },
}

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("connection string `{input}`: {reason}; accepted forms: {ACCEPTED_FORMS}")]
pub struct LinkUrlError {
    pub input: String,
    pub reason: String,
}

fn host_port(input: &str, rest: &str) -> Result<String, LinkUrlError> {
    let err = |reason: &str| LinkUrlError {
        input: input.to_string(),
        reason: reason.to_string(),
    };
    let (host, port) = rest
        .rsplit_once(':')
        .ok_or_else(|| err("expected HOST:PORT"))?;
    if host.is_empty() {
        return Err(err("empty host"));
    }
    port.parse::<u16>()
        .map_err(|_| err("port must be a number 0..=65535"))?;
    Ok(rest.to_string())
}

impl FromStr for LinkUrl {
    type Err = LinkUrlError;

    fn from_str(input: &str) -> Result<Self, Self::Err> {
        let err = |reason: &str| LinkUrlError {
            input: input.to_string(),
            reason: reason.to_string(),
        };
        let (scheme, rest) = input
            .split_once(':')
            .ok_or_else(|| err("missing the `kind:` prefix"))?;
        match scheme {
            "udpin" => {
                let a = host_port(input, rest)?;
                let addr = a.parse::<SocketAddr>().map_err(|_| {
                    err("udpin needs a numeric IP address to listen on, e.g. 0.0.0.0")
                })?;
                Ok(LinkUrl::UdpIn(addr))
            }
            "udpout" => Ok(LinkUrl::UdpOut(host_port(input, rest)?)),
            "tcpout" => Ok(LinkUrl::TcpOut(host_port(input, rest)?)),
            "serial" => {
                let (device, baud) = rest
                    .rsplit_once(':')
                    .ok_or_else(|| err("expected serial:DEVICE:BAUD"))?;
                if device.is_empty() {
                    return Err(err("empty device"));
                }
                let baud =
                    baud.parse::<u32>().ok().filter(|b| *b > 0).ok_or_else(|| {
                        err("baud must be a positive number, e.g. 57600 or 921600")
                    })?;
                Ok(LinkUrl::Serial {
                    device: device.to_string(),
                    baud,
                })
            }
            _ => Err(err(&format!("unknown kind `{scheme}`"))),
        }
    }
}

impl fmt::Display for LinkUrl {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LinkUrl::UdpIn(a) => write!(f, "udpin:{a}"),
            LinkUrl::UdpOut(a) => write!(f, "udpout:{a}"),
            LinkUrl::TcpOut(a) => write!(f, "tcpout:{a}"),
            LinkUrl::Serial { device, baud } => write!(f, "serial:{device}:{baud}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_the_four_forms_and_round_trips() {
        for s in [
            "udpin:0.0.0.0:14540",
            "udpout:127.0.0.1:14580",
            "tcpout:127.0.0.1:5760",
            "serial:/dev/ttyUSB0:921600",
            "tcpout:localhost:5760",
        ] {
            let u: LinkUrl = s.parse().unwrap();
            assert_eq!(u.to_string(), s);
        }
        assert_eq!(
            "serial:/dev/ttyACM0:57600".parse(),
            Ok(LinkUrl::Serial {
                device: "/dev/ttyACM0".into(),
                baud: 57600
            })
        );
    }

    #[test]
    fn errors_name_the_input_and_the_accepted_forms() {
        for bad in [
            "udp:1.2.3.4:5",
            "udpin:host",
            "udpin:myhost:14540",
            "tcpout:1.2.3.4:99999",
            "serial:/dev/ttyS0:fast",
            "14540",
        ] {
            let e = bad.parse::<LinkUrl>().unwrap_err().to_string();
            assert!(
                e.contains(bad)
                    && e.contains("udpin:0.0.0.0:14540")
                    && e.contains("serial:/dev/ttyUSB0:921600"),
                "{e}"
            );
        }
    }
}
