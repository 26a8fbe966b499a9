//! Where the broker is and who the mower is: the `--mqtt` URL
//! (`mqtt://USER:PASSWORD@HOST:PORT`, `mqtts://` for TLS) and the mower ID
//! that names its topics, checked before a mission starts.

use std::path::PathBuf;

use tankerino_config::MqttConfig;

/// The broker's port when the URL names none, plain and with TLS.
pub const DEFAULT_PORT: u16 = 1883;
/// See [`DEFAULT_PORT`].
pub const DEFAULT_TLS_PORT: u16 = 8883;
/// The longest mower ID.
pub const MAX_MOWER_ID: usize = 64;

/// Why the MQTT settings are unusable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SettingsError {
    /// The URL does not parse.
    #[error("the MQTT URL is not a URL: {0}")]
    Url(String),
    /// The scheme is neither `mqtt` nor `mqtts`.
    #[error("the MQTT URL's scheme is `{0}`; use mqtt:// or mqtts://")]
    Scheme(String),
    /// The URL names no host.
    #[error("the MQTT URL names no host")]
    NoHost,
    /// The URL has a path, a query or a fragment, which mean nothing here.
    #[error(
        "the MQTT URL has a path, query or fragment; give only mqtt://USER:PASSWORD@HOST:PORT"
    )]
    Extra,
    /// A user without a password, or a password without a user.
    #[error("the MQTT URL needs both a user and a password, or neither")]
    HalfCredentials,
    /// The mower ID is empty, too long or has characters topics cannot carry.
    #[error("mower ID `{0}`: use 1 to 64 of the letters A-Z, a-z, digits, `_` and `-`")]
    MowerId(String),
    /// A CA file is named for a connection without TLS.
    #[error("a CA file is named, but the MQTT URL is not mqtts://")]
    CaWithoutTls,
}

/// The checked settings of the MQTT gateway.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Settings {
    /// The broker's host name or address.
    pub host: String,
    /// The broker's port.
    pub port: u16,
    /// User name and password, when the broker asks for them.
    pub credentials: Option<(String, String)>,
    /// Whether the connection is TLS (`mqtts://`).
    pub tls: bool,
    /// A PEM file of the certificate authorities to trust; the system's
    /// roots when absent.
    pub ca_file: Option<PathBuf>,
    /// The mower's ID, which names its topics and its Home Assistant device.
    pub mower_id: String,
}

impl Settings {
    /// Checks the mission configuration's MQTT section.
    pub fn from_config(cfg: &MqttConfig) -> Result<Self, SettingsError> {
        Self::parse(&cfg.url, &cfg.mower_id, cfg.ca_file.clone())
    }

    /// Parses `url` and checks `mower_id`.
    pub fn parse(
        url: &str,
        mower_id: &str,
        ca_file: Option<PathBuf>,
    ) -> Result<Self, SettingsError> {
        check_mower_id(mower_id)?;
        let parsed = url::Url::parse(url).map_err(|e| SettingsError::Url(e.to_string()))?;
        let tls = match parsed.scheme() {
            "mqtt" | "tcp" => false,
            "mqtts" | "ssl" => true,
            other => return Err(SettingsError::Scheme(other.to_string())),
        };
        if ca_file.is_some() && !tls {
            return Err(SettingsError::CaWithoutTls);
        }
        let host = parsed
            .host_str()
            .filter(|h| !h.is_empty())
            .ok_or(SettingsError::NoHost)?;
        // An IPv6 literal comes back in brackets, which the socket does not take.
        let host = host
            .trim_start_matches('[')
            .trim_end_matches(']')
            .to_string();
        if !matches!(parsed.path(), "" | "/")
            || parsed.query().is_some()
            || parsed.fragment().is_some()
        {
            return Err(SettingsError::Extra);
        }
        let user = decode(parsed.username());
        let password = parsed.password().map(decode);
        let credentials = match (user.is_empty(), password) {
            (true, None) => None,
            (false, Some(p)) => Some((user, p)),
            _ => return Err(SettingsError::HalfCredentials),
        };
        let port = parsed
            .port()
            .unwrap_or(if tls { DEFAULT_TLS_PORT } else { DEFAULT_PORT });
        Ok(Self {
            host,
            port,
            credentials,
            tls,
            ca_file,
            mower_id: mower_id.to_string(),
        })
    }

    /// The broker as a log line may show it: without the password.
    pub fn broker(&self) -> String {
        let scheme = if self.tls { "mqtts" } else { "mqtt" };
        match &self.credentials {
            Some((user, _)) => format!("{scheme}://{user}@{}:{}", self.host, self.port),
            None => format!("{scheme}://{}:{}", self.host, self.port),
        }
    }
}

/// A mower ID is 1 to [`MAX_MOWER_ID`] of `[A-Za-z0-9_-]`: it is a topic
/// level and a Home Assistant node ID, where `/`, `+`, `#` and spaces
/// would break.
pub fn check_mower_id(id: &str) -> Result<(), SettingsError> {
    let ok = !id.is_empty()
        && id.len() <= MAX_MOWER_ID
        && id
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(SettingsError::MowerId(id.chars().take(80).collect()))
    }
}

/// A URL's user or password with its percent escapes decoded.
fn decode(s: &str) -> String {
    url::form_urlencoded::parse(format!("x={s}").as_bytes())
        .next()
        .map_or_else(String::new, |(_, v)| v.into_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_credentials_host_port_and_tls() {
        let s = Settings::parse("mqtt://mower:s%40cret@127.0.0.1:18830", "a", None).unwrap();
        assert_eq!(s.host, "127.0.0.1");
        assert_eq!(s.port, 18830);
        assert_eq!(s.credentials, Some(("mower".into(), "s@cret".into())));
        assert!(!s.tls);
        assert_eq!(s.broker(), "mqtt://mower@127.0.0.1:18830");
        let s = Settings::parse("mqtts://broker.lan", "tankerino", Some("ca.pem".into())).unwrap();
        assert!(s.tls);
        assert_eq!(s.port, DEFAULT_TLS_PORT);
        assert_eq!(s.credentials, None);
        let s = Settings::parse("mqtt://[::1]:1884", "b", None).unwrap();
        assert_eq!(s.host, "::1");
    }

    #[test]
    fn refuses_what_cannot_work() {
        let bad = [
            ("http://host", SettingsError::Scheme("http".into())),
            ("mqtt://user@host", SettingsError::HalfCredentials),
            ("mqtt://host/topic", SettingsError::Extra),
            ("mqtt://host?x=1", SettingsError::Extra),
        ];
        for (url, want) in bad {
            assert_eq!(Settings::parse(url, "a", None), Err(want), "{url}");
        }
        assert!(matches!(
            Settings::parse("not a url", "a", None),
            Err(SettingsError::Url(_))
        ));
        assert_eq!(
            Settings::parse("mqtt://host", "a", Some("ca.pem".into())),
            Err(SettingsError::CaWithoutTls)
        );
        for id in ["", "a/b", "a+", "#", "mower one", &"x".repeat(65)] {
            assert!(
                matches!(
                    Settings::parse("mqtt://h", id, None),
                    Err(SettingsError::MowerId(_))
                ),
                "{id}"
            );
        }
    }
}
