//! The saved maps as an attacker on the LAN probes them: the listing names
//! no folder of the machine; maps created, checked or uploaded at once are
//! bounded, and so is the number of saved maps; a YAML upload's numbers are
//! checked as a PNG's. Every refusal leaves the saved maps as they were,
//! file for file.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use reqwest::multipart::{Form, Part};
use reqwest::StatusCode;
use serde_json::{json, Value};
use tankerino_web_gateway::{MAPS_DIR, MAX_MAPS_IN_PROGRESS, MAX_SAVED_MAPS};
use tokio::io::AsyncWriteExt;
use tokio::net::TcpStream;

use crate::{eventually, Harness};

/// Every file under the saved maps' folder with its bytes.
fn saved_files(h: &Harness) -> BTreeMap<PathBuf, Vec<u8>> {
    fn walk(dir: &Path, root: &Path, out: &mut BTreeMap<PathBuf, Vec<u8>>) {
        let Ok(entries) = std::fs::read_dir(dir) else {
            return;
        };
        for e in entries.flatten() {
            let path = e.path();
            if e.file_type().unwrap().is_dir() {
                walk(&path, root, out);
            } else {
                let bytes = std::fs::read(&path).unwrap();
                out.insert(path.strip_prefix(root).unwrap().to_owned(), bytes);
            }
        }
    }
    let root = h.data.path().join(MAPS_DIR);
    let mut out = BTreeMap::new();
    walk(&root, &root, &mut out);
    out
}

fn png() -> Vec<u8> {
    tankerino_map::encode_gray8(2, 2, &[255, 255, 0, 255]).unwrap()
}

fn png_form(name: &str) -> Form {
    Form::new()
        .text("name", name.to_owned())
        .part("map", Part::bytes(png()).file_name("lawn.png"))
}

fn yaml_form(name: &str, yaml: &str) -> Form {
    Form::new()
        .text("name", name.to_owned())
        .part(
            "map",
            Part::bytes(yaml.as_bytes().to_vec()).file_name("lawn.yaml"),
        )
        .part("image", Part::bytes(png()).file_name("lawn.png"))
}

impl Harness {
    async fn send_form(&self, path: &str, form: Form) -> reqwest::Response {
        self.http
            .post(self.url(path))
            .bearer_auth(&self.token)
            .multipart(form)
            .send()
            .await
            .unwrap()
    }

    async fn create(&self, name: &str, side_m: f64) -> reqwest::Response {
        self.post(
            "/api/maps/create",
            json!({"name": name, "width_m": side_m, "height_m": side_m}),
            Some(&self.token),
        )
        .await
    }

    async fn listing(&self) -> Value {
        let r = self.http.get(self.url("/api/maps")).send().await.unwrap();
        assert_eq!(r.status(), StatusCode::OK);
        r.json().await.unwrap()
    }

    /// An upload whose headers and first body bytes are sent, the rest
    /// never: it is in progress until the stream is dropped.
    async fn stalled_upload(&self) -> TcpStream {
        let addr = self.gateway.as_ref().unwrap().local_addr();
        let mut stream = TcpStream::connect(addr).await.unwrap();
        let head = format!(
            "POST /api/maps/upload HTTP/1.1\r\nHost: {addr}\r\n\
             Authorization: Bearer {}\r\n\
             Content-Type: multipart/form-data; boundary=XyZ\r\n\
             Content-Length: 100000\r\n\r\n\
             --XyZ\r\nContent-Disposition: form-data; name=\"name\"\r\n\r\nslow\r\n\
             --XyZ\r\nContent-Disposition: form-data; name=\"map\"; filename=\"m.png\"\r\n\r\n\
             not yet",
            self.token
        );
        stream.write_all(head.as_bytes()).await.unwrap();
        stream
    }
}

async fn error_of(r: reqwest::Response, status: StatusCode) -> String {
    assert_eq!(r.status(), status);
    let body: Value = r.json().await.unwrap();
    body["error"].as_str().unwrap().to_owned()
}

#[tokio::test]
async fn the_map_list_names_no_folder_of_the_machine() {
    let h = Harness::start().await;
    assert_eq!(h.create("home", 3.0).await.status(), StatusCode::CREATED);
    let r = h.send_form("/api/maps/upload", png_form("lawn")).await;
    assert_eq!(r.status(), StatusCode::CREATED);
    let r = h.http.get(h.url("/api/maps")).send().await.unwrap();
    let text = r.text().await.unwrap();
    let data = h.data.path().display().to_string();
    assert!(!text.contains(&data), "the data path is shown: {text}");
    let parent = h.data.path().parent().unwrap().display().to_string();
    assert!(!text.contains(&parent), "a machine path is shown: {text}");
    let list: Value = serde_json::from_str(&text).unwrap();
    // `dir` is the maps' folder inside the data directory.
    assert_eq!(list["dir"], MAPS_DIR);
    let maps = list["maps"].as_array().unwrap();
    assert_eq!(maps.len(), 2);
    for m in maps {
        // What the New Map page shows of a map.
        for field in [
            "name",
            "width",
            "height",
            "width_m",
            "height_m",
            "resolution_m",
            "free_cells",
            "occupied_cells",
            "unknown_cells",
            "source",
        ] {
            assert!(!m[field].is_null(), "{field} missing: {m}");
        }
        // DATA_DIR/DIR/NAME/map.yaml is the map.
        let yaml = h
            .data
            .path()
            .join(list["dir"].as_str().unwrap())
            .join(m["name"].as_str().unwrap())
            .join("map.yaml");
        let loaded =
            tankerino_map::load_map(&yaml, 0.1, &tankerino_map::LoadLimits::default()).unwrap();
        assert_eq!(Some(loaded.width() as u64), m["width"].as_u64());
    }
    assert_eq!(maps[0]["name"], "home");
    assert_eq!(maps[0]["width"], 30);
    assert_eq!(maps[1]["name"], "lawn");
    h.finish().await;
}

#[tokio::test]
async fn creations_and_uploads_past_the_limit_at_once_are_refused() {
    let h = Harness::start().await;
    assert_eq!(h.create("home", 1.0).await.status(), StatusCode::CREATED);
    let mut stalled = Vec::new();
    for _ in 0..MAX_MAPS_IN_PROGRESS {
        stalled.push(h.stalled_upload().await);
    }
    // Once the stalled uploads hold the permits, a check is refused too.
    eventually(Duration::from_secs(5), || async {
        let r = h.send_form("/api/maps/check", png_form("probe")).await;
        (r.status() == StatusCode::SERVICE_UNAVAILABLE).then_some(())
    })
    .await
    .expect("the stalled uploads are in progress");
    let before = saved_files(&h);
    let e = error_of(h.create("busy", 1.0).await, StatusCode::SERVICE_UNAVAILABLE).await;
    assert!(
        e.contains(&format!("{MAX_MAPS_IN_PROGRESS} maps")) && e.contains("try again"),
        "{e}"
    );
    let r = h.send_form("/api/maps/upload", png_form("busy")).await;
    let e = error_of(r, StatusCode::SERVICE_UNAVAILABLE).await;
    assert!(e.contains("at once"), "{e}");
    assert_eq!(saved_files(&h), before, "nothing changed");

    // The stalled clients give up: their permits come back.
    drop(stalled);
    let r = eventually(Duration::from_secs(5), || async {
        let r = h.create("after", 1.0).await;
        (r.status() != StatusCode::SERVICE_UNAVAILABLE).then_some(r)
    })
    .await
    .expect("a creation is served again");
    assert_eq!(r.status(), StatusCode::CREATED);
    let names: Vec<Value> = h.listing().await["maps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].clone())
        .collect();
    assert_eq!(names, ["after", "home"]);
    h.finish().await;
}

#[tokio::test]
async fn eight_large_creations_at_once_save_exactly_the_accepted_ones() {
    let h = Harness::start().await;
    let hh = &h;
    let answers = futures_util::future::join_all((0..8).map(|i| async move {
        let h = hh;
        let r = h.create(&format!("big{i}"), 400.0).await;
        let status = r.status();
        let body: Value = r.json().await.unwrap();
        (i, status, body)
    }))
    .await;
    let mut made = Vec::new();
    let mut refused = 0;
    for (i, status, body) in answers {
        match status {
            StatusCode::CREATED => made.push(format!("big{i}")),
            StatusCode::SERVICE_UNAVAILABLE => {
                refused += 1;
                let e = body["error"].as_str().unwrap();
                assert!(e.contains("try again"), "{e}");
            }
            other => panic!("big{i}: {other} {body}"),
        }
    }
    // How many overlap depends on the machine's pace; what holds whatever
    // the pace: every answer is a map made or a busy refusal, and the store
    // holds exactly the maps made (the deterministic limit test is
    // creations_and_uploads_past_the_limit_at_once_are_refused).
    assert_eq!(made.len() + refused, 8);
    let names: Vec<String> = h.listing().await["maps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|m| m["name"].as_str().unwrap().to_owned())
        .collect();
    assert_eq!(names, made, "only the accepted ones are saved");
    let folders = std::fs::read_dir(h.data.path().join(MAPS_DIR))
        .unwrap()
        .count();
    assert_eq!(folders, made.len(), "no temporary folder left");
    h.finish().await;
}

#[tokio::test]
async fn no_more_than_the_limit_of_maps_is_saved() {
    let h = Harness::start().await;
    assert_eq!(h.create("m000", 1.0).await.status(), StatusCode::CREATED);
    // The rest of the limit, copied on disk.
    let maps = h.data.path().join(MAPS_DIR);
    for i in 1..MAX_SAVED_MAPS {
        let name = format!("m{i:03}");
        let dir = maps.join(&name);
        std::fs::create_dir(&dir).unwrap();
        for file in ["map.png", "map.yaml"] {
            std::fs::copy(maps.join("m000").join(file), dir.join(file)).unwrap();
        }
        let mut meta: Value =
            serde_json::from_slice(&std::fs::read(maps.join("m000/meta.json")).unwrap()).unwrap();
        meta["name"] = json!(name);
        std::fs::write(dir.join("meta.json"), meta.to_string()).unwrap();
    }
    assert_eq!(
        h.listing().await["maps"].as_array().unwrap().len(),
        MAX_SAVED_MAPS
    );
    let before = saved_files(&h);

    let limit = MAX_SAVED_MAPS.to_string();
    let e = error_of(
        h.create("one-more", 1.0).await,
        StatusCode::INSUFFICIENT_STORAGE,
    )
    .await;
    assert!(e.contains(&limit) && e.contains("saved maps"), "{e}");
    for form in [
        png_form("one-more"),
        yaml_form("one-more", "image: lawn.png\nresolution: 0.1\n"),
    ] {
        let r = h.send_form("/api/maps/upload", form).await;
        let e = error_of(r, StatusCode::INSUFFICIENT_STORAGE).await;
        assert!(e.contains(&limit), "{e}");
    }
    // A name that exists is still a conflict, not a new map.
    let e = error_of(h.create("m000", 1.0).await, StatusCode::CONFLICT).await;
    assert!(e.contains("exists"), "{e}");
    // A check saves nothing, so it is still served.
    let r = h.send_form("/api/maps/check", png_form("one-more")).await;
    assert_eq!(r.status(), StatusCode::OK);
    assert_eq!(saved_files(&h), before, "nothing changed");

    // Room again once a map is removed.
    std::fs::remove_dir_all(maps.join("m000")).unwrap();
    assert_eq!(
        h.create("one-more", 1.0).await.status(),
        StatusCode::CREATED
    );
    let e = error_of(
        h.create("two-more", 1.0).await,
        StatusCode::INSUFFICIENT_STORAGE,
    )
    .await;
    assert!(e.contains(&limit), "{e}");
    h.finish().await;
}

#[tokio::test]
async fn yaml_uploads_out_of_range_or_not_finite_are_refused() {
    let h = Harness::start().await;
    let good = "image: lawn.png\nresolution: 0.05\norigin: [-100000, 100000, 0]\n";
    let r = h
        .send_form("/api/maps/upload", yaml_form("far", good))
        .await;
    assert_eq!(r.status(), StatusCode::CREATED);
    let before = saved_files(&h);
    for (resolution, origin, says) in [
        ("1e-300", "0, 0, 0", "resolution"),
        ("0.001", "0, 0, 0", "resolution"),
        ("5", "0, 0, 0", "resolution"),
        ("0.1", "1e308, 0, 0", "origin x"),
        ("0.1", "0, -1e308, 0", "origin y"),
        ("0.1", "100001, 0, 0", "origin x"),
        ("nan", "0, 0, 0", "not a number"),
        ("0.1", "inf, 0, 0", "not a number"),
        ("0.1", "0, 1e400, 0", "not a number"),
        ("0.1", "0, 0, NaN", "not a number"),
    ] {
        let yaml = format!("image: lawn.png\nresolution: {resolution}\norigin: [{origin}]\n");
        for path in ["/api/maps/check", "/api/maps/upload"] {
            let r = h.send_form(path, yaml_form("bad", &yaml)).await;
            let e = error_of(r, StatusCode::UNPROCESSABLE_ENTITY).await;
            assert!(e.contains(says), "{path} {resolution} {origin}: {e}");
        }
    }
    assert_eq!(saved_files(&h), before, "nothing changed");
    h.finish().await;
}
