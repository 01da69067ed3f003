//! The dashboard's files carried at the end of the `mars` executable, so
//! that the binary and a models folder are all a machine needs.
//!
//! The binary is linked without them; `mars attach-site DIR --out FILE`
//! then writes a copy of itself with every file under DIR appended (`cargo
//! xtask release` does this once both are built, so the browser code and
//! the server compile at the same time). The loader ignores bytes past the
//! executable's own. What is appended, in order:
//!
//! - for each file: its path under DIR (`/`-separated) as a u32 length and
//!   UTF-8 bytes, then its size as a u64 and its bytes;
//! - the length of all of that as a u64;
//! - [`MAGIC`].
//!
//! Integers are little-endian. Attaching to a binary that carries files
//! already replaces them.

use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

/// The last bytes of an executable that carries site files.
pub const MAGIC: &[u8; 12] = b"MARS-SITE-v1";
/// The most bytes of files read back (the site is a few MiB).
const MAX_BYTES: u64 = 256 * 1024 * 1024;

/// Why site files could not be attached or read.
#[derive(Debug, thiserror::Error)]
pub enum BundleError {
    /// Reading or writing a file failed.
    #[error("{what} {path}: {source}")]
    Io {
        /// What was being done.
        what: &'static str,
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The appended part does not parse.
    #[error("the site files at the end of {0} are damaged")]
    Damaged(PathBuf),
    /// The folder has no dashboard.
    #[error("{0} holds no pkg/mars.wasm: build the site first (cargo xtask site)")]
    NoSite(PathBuf),
}

fn io(what: &'static str, path: &Path) -> impl FnOnce(std::io::Error) -> BundleError {
    let path = path.to_path_buf();
    move |source| BundleError::Io { what, path, source }
}

/// The files attached to the executable at `exe` (none when it carries
/// none), each with its path under the site root.
pub fn read(exe: &Path) -> Result<Vec<(String, Vec<u8>)>, BundleError> {
    let mut f = std::fs::File::open(exe).map_err(io("opening", exe))?;
    let Some((start, len)) = attached(&mut f, exe)? else {
        return Ok(Vec::new());
    };
    f.seek(SeekFrom::Start(start)).map_err(io("reading", exe))?;
    let mut part = Vec::new();
    f.take(len)
        .read_to_end(&mut part)
        .map_err(io("reading", exe))?;
    parse(&part).ok_or_else(|| BundleError::Damaged(exe.to_path_buf()))
}

/// Where the attached part starts and how long it is, if `f` has one.
fn attached(f: &mut std::fs::File, exe: &Path) -> Result<Option<(u64, u64)>, BundleError> {
    let size = f.metadata().map_err(io("reading", exe))?.len();
    let tail = (MAGIC.len() + 8) as u64;
    if size < tail {
        return Ok(None);
    }
    f.seek(SeekFrom::Start(size - tail))
        .map_err(io("reading", exe))?;
    let mut end = [0u8; 20];
    f.read_exact(&mut end).map_err(io("reading", exe))?;
    if &end[8..] != MAGIC {
        return Ok(None);
    }
    let len = u64::from_le_bytes(end[..8].try_into().expect("8 bytes"));
    if len > MAX_BYTES || len > size - tail {
        return Err(BundleError::Damaged(exe.to_path_buf()));
    }
    Ok(Some((size - tail - len, len)))
}

fn parse(mut part: &[u8]) -> Option<Vec<(String, Vec<u8>)>> {
    fn take<'a>(part: &mut &'a [u8], n: usize) -> Option<&'a [u8]> {
        let (head, rest) = part.split_at_checked(n)?;
        *part = rest;
        Some(head)
    }
    let mut files = Vec::new();
    while !part.is_empty() {
        let n = u32::from_le_bytes(take(&mut part, 4)?.try_into().ok()?);
        let path = std::str::from_utf8(take(&mut part, usize::try_from(n).ok()?)?).ok()?;
        let size = u64::from_le_bytes(take(&mut part, 8)?.try_into().ok()?);
        let bytes = take(&mut part, usize::try_from(size).ok()?)?;
        files.push((path.to_owned(), bytes.to_vec()));
    }
    Some(files)
}

/// Writes `out`: the executable `exe` without any files it carries, then
/// every file under `site`, executable like `exe`. Returns the files attached.
pub fn attach(exe: &Path, site: &Path, out: &Path) -> Result<usize, BundleError> {
    let mut files = Vec::new();
    collect(site, site, &mut files)?;
    if !files.iter().any(|(rel, _)| rel == "pkg/mars.wasm") {
        return Err(BundleError::NoSite(site.to_path_buf()));
    }
    let mut f = std::fs::File::open(exe).map_err(io("opening", exe))?;
    let own = match attached(&mut f, exe)? {
        Some((start, _)) => start,
        None => f.metadata().map_err(io("reading", exe))?.len(),
    };
    f.seek(SeekFrom::Start(0)).map_err(io("reading", exe))?;
    // Written beside `out`, then renamed over it: a running `out` (or a
    // hard link to it, as cargo makes) is never changed in place.
    let tmp = out.with_extension("attaching");
    let mut w = std::io::BufWriter::new(std::fs::File::create(&tmp).map_err(io("writing", &tmp))?);
    std::io::copy(&mut f.take(own), &mut w).map_err(io("writing", &tmp))?;
    let mut len = 0u64;
    for (rel, abs) in &files {
        let bytes = std::fs::read(abs).map_err(io("reading", abs))?;
        let path_len = u32::try_from(rel.len()).map_err(|_| BundleError::Damaged(abs.clone()))?;
        w.write_all(&path_len.to_le_bytes())
            .and_then(|()| w.write_all(rel.as_bytes()))
            .and_then(|()| w.write_all(&(bytes.len() as u64).to_le_bytes()))
            .and_then(|()| w.write_all(&bytes))
            .map_err(io("writing", &tmp))?;
        len += 4 + rel.len() as u64 + 8 + bytes.len() as u64;
    }
    w.write_all(&len.to_le_bytes())
        .and_then(|()| w.write_all(MAGIC))
        .and_then(|()| w.flush())
        .map_err(io("writing", &tmp))?;
    drop(w);
    let mode = std::fs::metadata(exe)
        .map_err(io("reading", exe))?
        .permissions();
    std::fs::set_permissions(&tmp, mode).map_err(io("writing", &tmp))?;
    std::fs::rename(&tmp, out).map_err(io("writing", out))?;
    Ok(files.len())
}

/// Every file under `dir`, with its path relative to `root` in `/` form, sorted.
fn collect(root: &Path, dir: &Path, files: &mut Vec<(String, PathBuf)>) -> Result<(), BundleError> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(io("reading", dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    paths.sort();
    for p in paths {
        if p.is_dir() {
            collect(root, &p, files)?;
        } else if p.is_file() {
            let rel = p
                .strip_prefix(root)
                .unwrap_or(&p)
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect::<Vec<_>>()
                .join("/");
            files.push((rel, p));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn site(dir: &Path) {
        std::fs::create_dir_all(dir.join("pkg")).unwrap();
        std::fs::write(dir.join("pkg/mars.wasm"), b"\0asm wasm").unwrap();
        std::fs::write(dir.join("pkg/mars.js"), b"js").unwrap();
        std::fs::write(dir.join("favicon.ico"), b"").unwrap();
    }

    #[test]
    fn attached_files_read_back_and_attaching_again_replaces_them() {
        let dir = std::env::temp_dir().join(format!("mars-bundle-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        site(&dir.join("site"));
        let exe = dir.join("exe");
        std::fs::write(&exe, b"\x7fELF and the rest").unwrap();
        assert!(
            read(&exe).unwrap().is_empty(),
            "a plain binary carries none"
        );
        let out = dir.join("mars");
        assert_eq!(attach(&exe, &dir.join("site"), &out).unwrap(), 3);
        let files = read(&out).unwrap();
        let names: Vec<&str> = files.iter().map(|(p, _)| p.as_str()).collect();
        assert_eq!(names, ["favicon.ico", "pkg/mars.js", "pkg/mars.wasm"]);
        assert_eq!(files[2].1, b"\0asm wasm");
        // Again, from the bundled binary, with a file changed: one copy of
        // the executable, the new files.
        std::fs::write(dir.join("site/pkg/mars.js"), b"new js").unwrap();
        let again = dir.join("mars2");
        attach(&out, &dir.join("site"), &again).unwrap();
        assert_eq!(read(&again).unwrap()[1].1, b"new js");
        let plain = std::fs::metadata(&exe).unwrap().len();
        let once = std::fs::metadata(&out).unwrap().len() - plain;
        assert_eq!(std::fs::metadata(&again).unwrap().len() - plain, once + 4);
        // A damaged tail is said, not served.
        let mut bytes = std::fs::read(&out).unwrap();
        let at = bytes.len() - MAGIC.len() - 8;
        bytes[at..at + 8].copy_from_slice(&u64::MAX.to_le_bytes());
        std::fs::write(&out, &bytes).unwrap();
        assert!(matches!(read(&out), Err(BundleError::Damaged(_))));
        // A folder without the dashboard is refused.
        std::fs::remove_file(dir.join("site/pkg/mars.wasm")).unwrap();
        assert!(matches!(
            attach(&exe, &dir.join("site"), &dir.join("none")),
            Err(BundleError::NoSite(_))
        ));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
