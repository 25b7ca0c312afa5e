//! The README's tour, run as written: its `./dev tandem up` becomes a
//! `tandem up` process on free ports, and every other line of the tour's
//! shell blocks runs in `bash`, in a fresh directory, against it — with a
//! `./dev` there that runs this build's `tandem` (as the real one does
//! after its set-up and build) and `TANDEM_SERVER` naming the platform.
//! Then what the tour says each command does is checked over gRPC and in
//! the files it wrote, so a renamed flag, a changed default or a command
//! that no longer does what the README says fails here.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use tandem_proto::v1::{self, ListJobsRequest, ListModelsRequest};

use crate::support::{Process, e2e, recorded_trials, succeeds};

/// The repository's root.
fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The shell lines of the README's "A tour" section, in order.
fn tour_lines() -> Vec<String> {
    let readme = std::fs::read_to_string(root().join("README.md")).expect("the README");
    let start = readme.find("\n## A tour\n").expect("the README has a tour");
    let section = &readme[start + 1..];
    let section = &section[..section[3..].find("\n## ").map_or(section.len(), |e| e + 3)];
    let (mut lines, mut in_sh) = (Vec::new(), false);
    for line in section.lines() {
        match line.trim() {
            "```sh" => in_sh = true,
            "```" => in_sh = false,
            l if in_sh && !l.is_empty() && !l.starts_with('#') => lines.push(l.to_owned()),
            _ => {}
        }
    }
    lines
}

/// A directory holding a `./dev` that runs `tandem` as the real one does
/// once set up, and the repository's `docs/` (the tour's example study).
fn workdir() -> tempfile::TempDir {
    use std::os::unix::fs::PermissionsExt;
    let dir = tempfile::TempDir::new().expect("a working directory");
    let dev = dir.path().join("dev");
    std::fs::write(
        &dev,
        format!(
            "#!/bin/sh\n[ \"$1\" = tandem ] || {{ echo \"the tour's ./dev runs tandem only\" >&2; exit 2; }}\nshift\nexec '{}' \"$@\"\n",
            env!("CARGO_BIN_EXE_tandem")
        ),
    )
    .unwrap();
    std::fs::set_permissions(&dev, std::fs::Permissions::from_mode(0o755)).unwrap();
    std::os::unix::fs::symlink(root().join("docs"), dir.path().join("docs")).unwrap();
    dir
}

/// Runs one tour line in `bash` in `dir` against the platform at `addr`.
async fn run(line: &str, dir: &Path, addr: &str) -> Output {
    let mut command = Command::new("bash");
    command
        .args(["-eo", "pipefail", "-c", line])
        .current_dir(dir)
        .env("TANDEM_SERVER", addr)
        .env_remove("TANDEM_TOKEN");
    succeeds(command).await
}

/// The stdout of the one tour line that contains `needle`.
fn printed<'a>(outputs: &'a [(String, Output)], needle: &str) -> &'a str {
    let mut found = outputs.iter().filter(|(line, _)| line.contains(needle));
    let (_, output) = found
        .next()
        .unwrap_or_else(|| panic!("no tour line has {needle:?}"));
    assert!(found.next().is_none(), "two tour lines have {needle:?}");
    std::str::from_utf8(&output.stdout).expect("text")
}

#[test]
fn every_command_of_the_readme_tour_runs_and_does_what_it_says() {
    e2e(async {
        let lines = tour_lines();
        assert_eq!(
            lines.first().map(String::as_str),
            Some("./dev tandem up"),
            "the tour starts the platform first"
        );
        assert!(
            lines[1..].iter().all(|l| l.starts_with("./dev tandem ")),
            "every tour command is a tandem command: {lines:?}"
        );
        let data = tempfile::TempDir::new().unwrap();
        let up = Process::up(data.path(), &[]);
        let channel = up.channel().await;
        let dir = workdir();

        let mut outputs = Vec::new();
        for line in &lines[1..] {
            let output = run(line, dir.path(), &up.addr).await;
            outputs.push((line.clone(), output));
        }

        // Each watched trial streamed its steps and ended.
        for seed_line in ["--human none", "--human medium"] {
            let out = printed(&outputs, seed_line);
            assert!(
                out.lines().count() > 3 && out.contains("goal"),
                "a watched trial streams its steps to its end: {out}"
            );
        }
        // The recorded shared trials are listed and exported, step by step.
        let recorded = recorded_trials(&channel).await;
        let shared: Vec<_> = recorded
            .iter()
            .filter(|t| t.kind == v1::TrialKind::Shared as i32)
            .collect();
        assert!(
            shared.len() >= 2,
            "two shared trials recorded: {recorded:?}"
        );
        let listed = printed(&outputs, "trial list");
        assert!(shared.iter().all(|t| listed.contains(&t.id)), "{listed}");
        let csv = std::fs::read_to_string(dir.path().join("shared.csv")).expect("shared.csv");
        let rows = csv.lines().count() - 1;
        assert!(rows > 0, "the export has steps: {csv}");
        assert!(
            csv.lines()
                .skip(1)
                .all(|row| shared.iter().any(|t| row.contains(&t.id))),
            "only shared trials' steps are exported"
        );

        // The Stage I job ran to its end and published a candidate.
        let jobs = v1::trainer_client::TrainerClient::new(channel.clone())
            .list_jobs(ListJobsRequest::default())
            .await
            .unwrap()
            .into_inner()
            .jobs;
        assert!(
            jobs.iter()
                .any(|j| j.state == v1::JobState::Succeeded as i32),
            "the tour's job succeeded: {jobs:?}"
        );
        let versions = v1::model_registry_client::ModelRegistryClient::new(channel.clone())
            .list(ListModelsRequest {
                name: "pretrain".into(),
            })
            .await
            .unwrap()
            .into_inner()
            .versions;
        assert!(
            versions.len() >= 2,
            "the job published a version: {versions:?}"
        );
        assert!(printed(&outputs, "model list").contains("pretrain"));

        // The study: three links, three participants, its export's files.
        let links = printed(&outputs, "study links");
        assert_eq!(
            links.lines().filter(|l| l.contains("/p/")).count(),
            3,
            "{links}"
        );
        let codes: Vec<_> = links
            .lines()
            .filter_map(|l| l.rsplit("/p/").next())
            .collect();
        let participants = printed(&outputs, "study participants");
        assert!(
            codes.iter().all(|c| participants.contains(c)),
            "{participants}"
        );
        let export = dir.path().join("first-study");
        for file in [
            "README.md",
            "study.json",
            "participants.jsonl",
            "trials.jsonl",
        ] {
            assert!(export.join(file).exists(), "the study export has {file}");
        }

        drop(up);
    });
}

/// Every relative link of the README and the guides in `docs/` names a
/// file that exists (the guides were moved out of the README; a link that
/// a later move breaks fails here).
#[test]
fn the_readme_and_the_guides_link_only_to_files_that_exist() {
    let docs = root().join("docs");
    let mut pages = vec![root().join("README.md")];
    for entry in std::fs::read_dir(&docs).expect("docs/") {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "md") {
            pages.push(path);
        }
    }
    assert!(pages.len() > 5, "the guides are in docs/: {pages:?}");
    let mut broken = Vec::new();
    for page in &pages {
        let text = std::fs::read_to_string(page).unwrap();
        for (at, _) in text.match_indices("](") {
            let target = &text[at + 2..];
            let target = &target[..target.find([')', ' ']).unwrap_or(target.len())];
            let file = target.split('#').next().unwrap_or_default();
            if file.is_empty() || file.contains("://") {
                continue;
            }
            if !page.parent().unwrap().join(file).exists() {
                broken.push(format!("{}: {target}", page.display()));
            }
        }
    }
    assert!(broken.is_empty(), "links to nothing: {broken:?}");
}
