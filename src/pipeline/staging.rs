//! All-or-nothing output directories: a new set is written aside and swapped in by renames.
use crate::study::runner::RunError;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

static STAGING_COUNTER: AtomicUsize = AtomicUsize::new(0);

/// Write a directory all-or-nothing: `write` fills a fresh staging directory beside `dir`
/// (`.<name>.staging-<pid>-<n>`), which then replaces `dir` by two renames (the old set moves
/// aside to `.<name>.old-<pid>-<n>` and is removed). If `write` fails, or `stop` is set before
/// the swap, `dir` keeps its previous complete contents. Leftovers of killed processes (their
/// pid is gone) are removed first.
///
/// Writers into the same parent are serialised by an advisory lock (flock) on the parent
/// directory, held from the first look at `dir` to the swap: two processes writing one study's outputs at once
/// (two `granstudy run`s sharing a cache) each see the other's complete set, never a half-swapped
/// one, and the second's rename never meets a directory that appeared while it was writing.
///
/// `dir` must be a directory or absent: anything else is refused before anything is written.
/// Top-level entries of the old `dir` that `write` did not produce and whose names are not in
/// `owned` (the names granstudy writes there) are copied into the new set untouched; their names
/// are returned. Entries named in `owned` are granstudy's: replaced whole, or dropped when the new
/// set has none.
pub fn replace_dir<T>(
    dir: &Path,
    owned: &[&str],
    stop: &AtomicBool,
    write: impl FnOnce(&Path) -> Result<T, RunError>,
) -> Result<(T, Vec<String>), RunError> {
    let err = |p: &Path, e: std::io::Error| RunError::Data(format!("{}: {e}", p.display()));
    let parent = dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = dir
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "out".into());
    std::fs::create_dir_all(parent).map_err(|e| err(parent, e))?;
    // The parent directory itself is the lock (flock on its descriptor): no lock file is left
    // beside the outputs. Released when `lock` drops, on every return below.
    let lock = std::fs::File::open(parent).map_err(|e| err(parent, e))?;
    lock.lock().map_err(|e| err(parent, e))?;
    let had_old = match std::fs::symlink_metadata(dir) {
        Ok(m) if m.is_dir() => true,
        Ok(m) => {
            let what = if m.file_type().is_symlink() {
                "a symbolic link"
            } else if m.is_file() {
                "a regular file"
            } else {
                "not a directory"
            };
            return Err(RunError::Data(format!(
                "{} is not a directory ({what}): granstudy writes the study's outputs there; \
                 move it away or remove it",
                dir.display()
            )));
        }
        Err(_) => false,
    };
    if let Ok(rd) = std::fs::read_dir(parent) {
        for e in rd.flatten() {
            let n = e.file_name().to_string_lossy().to_string();
            let Some(rest) = n
                .strip_prefix(&format!(".{name}.staging-"))
                .or_else(|| n.strip_prefix(&format!(".{name}.old-")))
            else {
                continue;
            };
            let pid = rest.split('-').next().unwrap_or("");
            let alive = Path::new("/proc").join(pid).exists() || !Path::new("/proc/self").exists();
            if !alive {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
    let n = STAGING_COUNTER.fetch_add(1, Ordering::SeqCst);
    let tag = format!("{}-{n}", std::process::id());
    let staging = parent.join(format!(".{name}.staging-{tag}"));
    let _ = std::fs::remove_dir_all(&staging);
    std::fs::create_dir(&staging).map_err(|e| err(&staging, e))?;
    let discard = |e: RunError| {
        let _ = std::fs::remove_dir_all(&staging);
        Err(e)
    };
    let out = match write(&staging) {
        Ok(x) if !stop.load(Ordering::SeqCst) => x,
        Ok(_) => {
            return discard(RunError::Interrupted {
                done: 0,
                total: 0,
                unreached: 0,
            })
        }
        Err(e) => return discard(e),
    };
    // Copied, not moved: until the swap the old set stays complete, so a crash loses nothing.
    let mut kept = Vec::new();
    if had_old {
        let rd = match std::fs::read_dir(dir) {
            Ok(rd) => rd,
            Err(e) => return discard(err(dir, e)),
        };
        let mut names: Vec<_> = rd.flatten().map(|e| e.file_name()).collect();
        names.sort();
        for n in names {
            let s = n.to_string_lossy().to_string();
            let to = staging.join(&n);
            if owned.contains(&s.as_str()) || std::fs::symlink_metadata(&to).is_ok() {
                continue;
            }
            if let Err(e) = copy_tree(&dir.join(&n), &to) {
                return discard(err(&dir.join(&n), e));
            }
            kept.push(s);
        }
    }
    let old = parent.join(format!(".{name}.old-{tag}"));
    if had_old {
        if let Err(e) = std::fs::rename(dir, &old) {
            return discard(err(dir, e));
        }
    }
    if let Err(e) = std::fs::rename(&staging, dir) {
        if had_old {
            let _ = std::fs::rename(&old, dir);
        }
        return discard(err(dir, e));
    }
    if had_old {
        let _ = std::fs::remove_dir_all(&old);
    }
    Ok((out, kept))
}

/// Copy `from` to `to`: files with their permissions, directories recursively, symbolic links as
/// links.
fn copy_tree(from: &Path, to: &Path) -> std::io::Result<()> {
    let m = std::fs::symlink_metadata(from)?;
    if m.file_type().is_symlink() {
        std::os::unix::fs::symlink(std::fs::read_link(from)?, to)
    } else if m.is_dir() {
        std::fs::create_dir(to)?;
        for e in std::fs::read_dir(from)? {
            let e = e?;
            copy_tree(&e.path(), &to.join(e.file_name()))?;
        }
        Ok(())
    } else {
        std::fs::copy(from, to).map(|_| ())
    }
}
