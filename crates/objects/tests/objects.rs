//! The same operations on the local filesystem, in memory and on S3 (moto) give the same
//! results, and failures leave nothing behind.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use bytes::Bytes;
use roadtruth_objects::moto::{BUCKET, MotoServer};
use roadtruth_objects::{ObjectKey, Objects, ObjectsError, PART_SIZE_BYTES, Stored};
use sha2::{Digest, Sha256};

/// Larger than two parts, so an upload takes three.
const BIG_FILE_BYTES: usize = 20_000_000;

fn key(s: &str) -> ObjectKey {
    ObjectKey::new(s).expect("test keys are valid")
}

fn sha256_hex(bytes: &[u8]) -> String {
    use std::fmt::Write;
    Sha256::digest(bytes)
        .iter()
        .fold(String::new(), |mut s, b| {
            write!(s, "{b:02x}").expect("writing to a String cannot fail");
            s
        })
}

/// Deterministic bytes that do not compress or repeat per part.
fn noise(len: usize, seed: u64) -> Vec<u8> {
    let mut state = seed | 1;
    (0..len)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 24) as u8
        })
        .collect()
}

/// Every file below `dir` as relative path → contents.
fn read_tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut files = BTreeMap::new();
    let mut pending = vec![dir.to_path_buf()];
    while let Some(current) = pending.pop() {
        for entry in std::fs::read_dir(&current).expect("readable test dir") {
            let path = entry.expect("readable entry").path();
            if path.is_dir() {
                pending.push(path);
            } else {
                let relative = path
                    .strip_prefix(dir)
                    .expect("below dir")
                    .to_str()
                    .expect("UTF-8 test names")
                    .to_string();
                files.insert(relative, std::fs::read(&path).expect("readable test file"));
            }
        }
    }
    files
}

/// Inputs shared by every backend: a big file and a folder recording.
struct Inputs {
    _dir: tempfile::TempDir,
    big: PathBuf,
    big_bytes: Vec<u8>,
    tree: PathBuf,
}

fn inputs() -> Inputs {
    let dir = tempfile::tempdir().expect("tempdir");
    let big = dir.path().join("drive.mcap");
    let big_bytes = noise(BIG_FILE_BYTES, 7);
    std::fs::write(&big, &big_bytes).expect("write big file");
    let tree = dir.path().join("rosbag2_folder");
    for (name, bytes) in [
        (
            "metadata.yaml",
            b"rosbag2_bagfile_information:\n  version: 5\n".to_vec(),
        ),
        ("drive_0.db3", noise(300_000, 3)),
        ("calib/cam_to_cam.txt", b"P_rect_02: 1 0 0\n".to_vec()),
        ("calib/deeper/empty.bin", Vec::new()),
        ("velodyne_points/data/0000000000.bin", noise(50_000, 5)),
    ] {
        let path = tree.join(name);
        std::fs::create_dir_all(path.parent().expect("has a parent")).expect("mkdir");
        std::fs::write(path, bytes).expect("write tree file");
    }
    Inputs {
        _dir: dir,
        big,
        big_bytes,
        tree,
    }
}

/// The `sha256sum`-listing hash that `put_dir` documents, computed independently.
fn listing_hash(tree: &BTreeMap<String, Vec<u8>>) -> String {
    let mut listing = String::new();
    for (name, bytes) in tree {
        let line = [sha256_hex(bytes).as_str(), "  ", name, "\n"].concat();
        listing.push_str(&line);
    }
    sha256_hex(listing.as_bytes())
}

/// What one backend answered, compared across backends.
#[derive(Debug, PartialEq, Eq)]
struct Outcome {
    big: Stored,
    tree: Stored,
    streamed: Stored,
    listed: Vec<(ObjectKey, u64)>,
    downloaded_tree: BTreeMap<String, Vec<u8>>,
}

/// put_bytes/get_bytes, put_file, download, put_dir, list, download_prefix, writer,
/// exists and delete_prefix, with assertions against the inputs.
async fn run_sequence(objects: &Objects, inputs: &Inputs) -> Outcome {
    let out = tempfile::tempdir().expect("tempdir");

    let note = key("overlays/rec1/000001.jpg");
    objects
        .put_bytes(&note, Bytes::from_static(b"\xff\xd8jpeg"))
        .await
        .expect("put_bytes");
    assert_eq!(
        objects.get_bytes(&note).await.expect("get_bytes"),
        &b"\xff\xd8jpeg"[..]
    );
    assert!(objects.exists(&note).await.expect("exists"));
    assert!(
        !objects
            .exists(&key("overlays/rec1/missing.jpg"))
            .await
            .expect("exists")
    );
    assert_eq!(
        objects.get_range(&note, 2..6).await.expect("range"),
        &b"jpeg"[..]
    );
    assert_eq!(objects.size(&note).await.expect("size"), 6);

    let big_key = key("recordings/r1/drive.mcap");
    let big = objects
        .put_file(&big_key, &inputs.big)
        .await
        .expect("put_file");
    assert_eq!(big.size, BIG_FILE_BYTES as u64);
    assert_eq!(big.sha256, sha256_hex(&inputs.big_bytes));
    let dest = out.path().join("drive.mcap");
    let written = objects.download(&big_key, &dest).await.expect("download");
    assert_eq!(written, BIG_FILE_BYTES as u64);
    assert!(
        std::fs::read(&dest).expect("downloaded") == inputs.big_bytes,
        "download differs"
    );
    assert!(!out.path().join("drive.mcap.partial").exists());

    let tree_key = key("recordings/r2");
    let tree = objects
        .put_dir(&tree_key, &inputs.tree)
        .await
        .expect("put_dir");
    let expected_tree = read_tree(&inputs.tree);
    assert_eq!(
        tree.size,
        expected_tree.values().map(|b| b.len() as u64).sum::<u64>()
    );
    assert_eq!(tree.sha256, listing_hash(&expected_tree));

    let listed = objects.list(&tree_key).await.expect("list");
    let expected_list: Vec<(ObjectKey, u64)> = expected_tree
        .iter()
        .map(|(name, bytes)| (tree_key.join(name).expect("valid"), bytes.len() as u64))
        .collect();
    assert_eq!(listed, expected_list);
    // Whole segments only: `recordings/r` lists nothing of `recordings/r1` or `r2`.
    assert!(
        objects
            .list(&key("recordings/r"))
            .await
            .expect("list")
            .is_empty()
    );
    assert_eq!(
        objects.list(&key("recordings")).await.expect("list").len(),
        expected_tree.len() + 1
    );

    let dest_dir = out.path().join("r2");
    let written = objects
        .download_prefix(&tree_key, &dest_dir)
        .await
        .expect("download_prefix");
    let downloaded_tree = read_tree(&dest_dir);
    assert_eq!(downloaded_tree, expected_tree);
    assert_eq!(written, tree.size);
    assert!(!out.path().join("r2.partial").exists());
    // Into a directory that is not empty: refused, nothing touched.
    match objects.download_prefix(&tree_key, &dest_dir).await {
        Err(ObjectsError::DestinationNotEmpty { .. }) => {}
        other => panic!("download into a full directory gave {other:?}"),
    }

    let streamed_key = key("models/m1/model.onnx");
    let mut writer = objects.writer(&streamed_key);
    let streamed_bytes = noise(2 * PART_SIZE_BYTES + 12_345, 11);
    for chunk in streamed_bytes.chunks(1_000_003) {
        writer.write(chunk).await.expect("write");
    }
    assert_eq!(writer.written(), streamed_bytes.len() as u64);
    let streamed = writer.finish().await.expect("finish");
    assert_eq!(streamed.size, streamed_bytes.len() as u64);
    assert_eq!(streamed.sha256, sha256_hex(&streamed_bytes));
    assert!(
        objects.get_bytes(&streamed_key).await.expect("get") == streamed_bytes[..],
        "writer object differs"
    );

    // A small streamed object goes up in one request.
    let small_key = key("models/m1/manifest.toml");
    let mut writer = objects.writer(&small_key);
    writer.write(b"name = ").await.expect("write");
    writer.write(b"\"m1\"\n").await.expect("write");
    let small = writer.finish().await.expect("finish");
    assert_eq!(small.sha256, sha256_hex(b"name = \"m1\"\n"));
    assert_eq!(
        objects.get_bytes(&small_key).await.expect("get"),
        &b"name = \"m1\"\n"[..]
    );

    objects
        .delete_prefix(&tree_key)
        .await
        .expect("delete_prefix");
    assert!(objects.list(&tree_key).await.expect("list").is_empty());
    match objects
        .download_prefix(&tree_key, &out.path().join("gone"))
        .await
    {
        Err(e @ ObjectsError::NotFound { .. }) => assert!(!e.is_transient()),
        other => panic!("download of a deleted prefix gave {other:?}"),
    }
    assert!(!out.path().join("gone").exists() && !out.path().join("gone.partial").exists());
    // delete_prefix also removes the object named by the prefix (a one-file recording).
    objects
        .delete_prefix(&big_key)
        .await
        .expect("delete_prefix");
    assert!(!objects.exists(&big_key).await.expect("exists"));
    objects
        .delete_prefix(&big_key)
        .await
        .expect("deleting nothing succeeds");

    let left: Vec<ObjectKey> = [
        objects.list(&key("recordings")).await.expect("list"),
        objects.list(&key("models")).await.expect("list"),
        objects.list(&key("overlays")).await.expect("list"),
    ]
    .concat()
    .into_iter()
    .map(|(k, _)| k)
    .collect();
    // Sorted by key within each listing.
    assert_eq!(left, [small_key, streamed_key, note]);

    Outcome {
        big,
        tree,
        streamed,
        listed,
        downloaded_tree,
    }
}

/// A download of a missing key is NotFound and leaves no file, partial or whole.
async fn missing_key_leaves_nothing(objects: &Objects) {
    let out = tempfile::tempdir().expect("tempdir");
    let dest = out.path().join("x.mcap");
    let missing = key("recordings/nope/x.mcap");
    match objects.download(&missing, &dest).await {
        Err(e @ ObjectsError::NotFound { .. }) => {
            assert!(!e.is_transient());
            let message = e.to_string();
            assert!(message.contains("recordings/nope/x.mcap"), "{message}");
            assert!(message.contains(&objects.redacted_url()), "{message}");
        }
        other => panic!("download of a missing key gave {other:?}"),
    }
    assert!(
        std::fs::read_dir(out.path())
            .expect("readable")
            .next()
            .is_none(),
        "something was left behind"
    );
    assert!(matches!(
        objects.get_bytes(&missing).await,
        Err(ObjectsError::NotFound { .. })
    ));
    assert!(matches!(
        objects.size(&missing).await,
        Err(ObjectsError::NotFound { .. })
    ));
}

/// An aborted (or dropped) writer stores nothing, whether or not parts were sent.
async fn aborted_writer_leaves_nothing(objects: &Objects) {
    let aborted = key("uploads/u1/data.bin");
    let mut writer = objects.writer(&aborted);
    writer
        .write(&noise(PART_SIZE_BYTES + 10, 1))
        .await
        .expect("write");
    writer.abort().await.expect("abort");
    let small = key("uploads/u2/data.bin");
    let mut writer = objects.writer(&small);
    writer.write(b"not stored").await.expect("write");
    writer.abort().await.expect("abort");
    assert!(!objects.exists(&aborted).await.expect("exists"));
    assert!(!objects.exists(&small).await.expect("exists"));
    assert!(
        objects
            .list(&key("uploads"))
            .await
            .expect("list")
            .is_empty()
    );
}

/// A folder with an unstorable name is refused before anything is stored.
async fn unstorable_folder_stores_nothing(objects: &Objects) {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join("good.bin"), b"x").expect("write");
    std::fs::write(dir.path().join("bad name.bin"), b"y").expect("write");
    let prefix = key("recordings/bad");
    match objects.put_dir(&prefix, dir.path()).await {
        Err(ObjectsError::UnstorableName { path, reason, .. }) => {
            assert_eq!(path, dir.path().join("bad name.bin"));
            assert_eq!(reason, "contains whitespace");
        }
        other => panic!("put_dir with a bad name gave {other:?}"),
    }
    assert!(objects.list(&prefix).await.expect("list").is_empty());
    let empty = tempfile::tempdir().expect("tempdir");
    std::fs::create_dir(empty.path().join("sub")).expect("mkdir");
    assert!(matches!(
        objects.put_dir(&prefix, empty.path()).await,
        Err(ObjectsError::EmptyDir { .. })
    ));
}

#[tokio::test]
async fn the_sequence_on_a_local_directory_matches_memory() {
    let inputs = inputs();
    let root = tempfile::tempdir().expect("tempdir");
    let local =
        Objects::from_url(root.path().to_str().expect("UTF-8 temp path")).expect("local store");
    let memory = Objects::from_url("memory://").expect("memory store");
    let on_disk = run_sequence(&local, &inputs).await;
    let in_memory = run_sequence(&memory, &inputs).await;
    assert_eq!(on_disk, in_memory);
    // Only the three objects left by the sequence are on disk: no staging file, no empty
    // folder of the deleted recordings.
    let mut names: Vec<String> = read_tree(root.path()).into_keys().collect();
    names.sort();
    assert_eq!(
        names,
        [
            "models/m1/manifest.toml",
            "models/m1/model.onnx",
            "overlays/rec1/000001.jpg"
        ]
    );
    assert!(!root.path().join("recordings").exists());
}

#[tokio::test]
async fn file_urls_and_plain_paths_open_the_same_directory() {
    let root = tempfile::tempdir().expect("tempdir");
    let dir = root.path().join("created/by/open");
    let by_path = Objects::from_url(dir.to_str().expect("UTF-8")).expect("open by path");
    assert!(dir.is_dir());
    let url = format!("file://{}", dir.display());
    let by_url = Objects::from_url(&url).expect("open by URL");
    assert_eq!(by_path.redacted_url(), by_url.redacted_url());
    assert!(by_url.redacted_url().starts_with("file:///"));
    let k = key("a/b.txt");
    by_path
        .put_bytes(&k, Bytes::from_static(b"same"))
        .await
        .expect("put");
    assert_eq!(by_url.get_bytes(&k).await.expect("get"), &b"same"[..]);
    // Objects can be read in place.
    let in_place = by_url.local_path(&k).expect("local backend");
    assert_eq!(
        in_place,
        std::fs::canonicalize(&dir).expect("exists").join("a/b.txt")
    );
    assert_eq!(std::fs::read(in_place).expect("readable"), b"same");
    assert_eq!(
        Objects::from_url("memory://")
            .expect("memory")
            .local_path(&k),
        None
    );
}

#[tokio::test]
async fn missing_keys_aborted_writers_and_bad_folders_leave_nothing_on_local_and_memory() {
    let root = tempfile::tempdir().expect("tempdir");
    let local = Objects::from_url(root.path().to_str().expect("UTF-8")).expect("local store");
    for objects in [local, Objects::from_url("memory://").expect("memory")] {
        missing_key_leaves_nothing(&objects).await;
        aborted_writer_leaves_nothing(&objects).await;
        unstorable_folder_stores_nothing(&objects).await;
    }
    let files = read_tree(root.path());
    assert!(
        files.is_empty(),
        "left on disk: {:?}",
        files.keys().collect::<Vec<_>>()
    );
}

#[tokio::test]
async fn a_symlink_in_a_folder_is_refused_not_followed() {
    let dir = tempfile::tempdir().expect("tempdir");
    std::fs::write(dir.path().join("a.bin"), b"x").expect("write");
    std::os::unix::fs::symlink("/etc/hostname", dir.path().join("link")).expect("symlink");
    let objects = Objects::from_url("memory://").expect("memory");
    match objects.put_dir(&key("recordings/l"), dir.path()).await {
        Err(ObjectsError::NotARegularFile { path, .. }) => {
            assert_eq!(path, dir.path().join("link"));
        }
        other => panic!("put_dir with a symlink gave {other:?}"),
    }
    assert!(
        objects
            .list(&key("recordings/l"))
            .await
            .expect("list")
            .is_empty()
    );
}

#[test]
fn bad_keys_and_bad_urls_are_refused() {
    for bad in ["../x", "/abs", "a//b", "a/../b", "", "a b", "a/"] {
        assert!(
            matches!(ObjectKey::new(bad), Err(ObjectsError::InvalidKey { .. })),
            "{bad:?} accepted"
        );
    }
    for bad in [
        "gs://bucket/x",
        "s3://bucket/../x",
        "s3://user:secret@bucket",
        "memory://name",
    ] {
        match Objects::from_url(bad) {
            Err(e) => {
                assert!(!e.is_transient());
                assert!(!e.to_string().contains("secret"), "{e}");
            }
            Ok(_) => panic!("{bad} accepted"),
        }
    }
    for (url, option) in [("memory://", "region"), ("s3://bucket", "no_such_option")] {
        match Objects::from_url_with(url, &[(option, "x")]) {
            Err(e @ ObjectsError::InvalidUrl { .. }) => {
                assert!(e.to_string().contains(option), "{url}: {e}");
            }
            other => panic!("{url} with {option}: {other:?}"),
        }
    }
}

#[tokio::test]
async fn the_sequence_on_s3_matches_the_local_directory() {
    let Some(moto) = MotoServer::start().expect("moto starts") else {
        return;
    };
    let inputs = inputs();
    let root = tempfile::tempdir().expect("tempdir");
    let local = Objects::from_url(root.path().to_str().expect("UTF-8")).expect("local store");
    let s3 = moto.objects(&moto.url(BUCKET)).expect("s3 store");
    assert_eq!(s3.redacted_url(), format!("s3://{BUCKET}"));
    assert_eq!(s3.local_path(&key("a")), None);

    let on_disk = run_sequence(&local, &inputs).await;
    let on_s3 = run_sequence(&s3, &inputs).await;
    assert_eq!(on_disk, on_s3);

    // A prefix in the URL keeps a deployment's objects apart; keys are relative to it.
    moto.create_bucket("shared").expect("bucket");
    let prefixed = moto
        .objects("s3://shared/roadtruth/prod")
        .expect("prefixed store");
    let whole = moto.objects("s3://shared").expect("whole bucket");
    prefixed
        .put_bytes(&key("models/x.onnx"), Bytes::from_static(b"onnx"))
        .await
        .expect("put");
    assert_eq!(
        whole.list(&key("roadtruth")).await.expect("list"),
        [(key("roadtruth/prod/models/x.onnx"), 4)]
    );
    assert_eq!(
        prefixed.list(&key("models")).await.expect("list"),
        [(key("models/x.onnx"), 4)]
    );

    moto.create_bucket("failures").expect("bucket");
    let failures = moto.objects("s3://failures").expect("store");
    missing_key_leaves_nothing(&failures).await;
    aborted_writer_leaves_nothing(&failures).await;
    unstorable_folder_stores_nothing(&failures).await;

    // A missing bucket is an error naming it, not a panic.
    let nowhere = moto.objects("s3://no-such-bucket").expect("store");
    let e = nowhere
        .put_bytes(&key("a"), Bytes::from_static(b"a"))
        .await
        .expect_err("no bucket");
    assert!(e.to_string().contains("s3://no-such-bucket"), "{e}");
    assert!(!e.to_string().contains("testing"), "credentials in {e}");
}
