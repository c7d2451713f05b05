//! The page and its libraries, embedded in the binary: nothing to install or build to serve
//! it. The libraries are vendored from the npm registry at pinned versions with their licences
//! (`assets/vendor/VERSIONS`, refreshed by `scripts/refresh-web-vendor.sh`).

/// One embedded file.
#[derive(Debug, Clone, Copy)]
pub struct Asset {
    /// Its path under `/assets/`.
    pub path: &'static str,
    /// Its media type.
    pub content_type: &'static str,
    /// Its bytes.
    pub bytes: &'static [u8],
}

macro_rules! assets {
    ($($path:literal => $type:expr),* $(,)?) => {
        /// Every embedded file.
        pub const ASSETS: &[Asset] = &[
            $(Asset {
                path: $path,
                content_type: $type,
                bytes: include_bytes!(concat!("../assets/", $path)),
            }),*
        ];
    };
}

const JS: &str = "text/javascript; charset=utf-8";

assets! {
    "index.html" => "text/html; charset=utf-8",
    "style.css" => "text/css; charset=utf-8",
    "app.js" => JS,
    "view3d.js" => JS,
    "plots.js" => JS,
    "teach.js" => JS,
    "vendor/VERSIONS" => "text/plain; charset=utf-8",
    "vendor/three/LICENSE" => "text/plain; charset=utf-8",
    "vendor/view3d-libs.min.js" => JS,
    "vendor/urdf-loader/LICENSE" => "text/plain; charset=utf-8",
    "vendor/uplot/LICENSE" => "text/plain; charset=utf-8",
    "vendor/uplot/dist/uPlot.iife.min.js" => JS,
    "vendor/uplot/dist/uPlot.min.css" => "text/css; charset=utf-8",
}

/// The embedded file at `path` (under `/assets/`).
pub fn find(path: &str) -> Option<&'static Asset> {
    ASSETS.iter().find(|a| a.path == path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_asset_is_there_and_scripts_are_scripts() {
        assert!(find("index.html").is_some());
        assert!(find("../Cargo.toml").is_none());
        for a in ASSETS {
            assert!(!a.bytes.is_empty(), "{} is empty", a.path);
            if a.content_type == JS {
                let text = std::str::from_utf8(a.bytes).unwrap();
                assert!(
                    !text.trim_start().starts_with('<'),
                    "{} is not a script",
                    a.path
                );
            }
        }
    }
}
