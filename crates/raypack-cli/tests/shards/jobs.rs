//! The job files under assets/jobs: the Slurm scripts pass `bash -n` and their array size
//! equals the part count they pass to raypack; the Kubernetes manifest parses and is an
//! Indexed Job with a GPU limit, a shared volume and the image the Dockerfile beside it
//! builds; and every raypack flag the files (and their README) use exists.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;

use crate::yaml::{Node, parse_documents};

fn jobs_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/jobs")
}

fn read(name: &str) -> String {
    let p = jobs_dir().join(name);
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The number after `NAME=` on a line of its own.
fn shell_number(script: &str, name: &str) -> u32 {
    script
        .lines()
        .find_map(|l| l.trim().strip_prefix(&format!("{name}=")))
        .and_then(|v| v.trim().parse().ok())
        .unwrap_or_else(|| panic!("no {name}=<number> line"))
}

#[test]
fn slurm_arrays_run_one_part_per_task() {
    for (script, count_var, part_flag) in [
        ("slurm_animate.sh", "SHARDS", "--shard"),
        ("slurm_still.sh", "BANDS", "--tile"),
    ] {
        let path = jobs_dir().join(script);
        let o = Command::new("bash")
            .arg("-n")
            .arg(&path)
            .output()
            .expect("run bash");
        assert!(
            o.status.success(),
            "bash -n {script}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let text = read(script);
        let sbatch = |key: &str| {
            text.lines()
                .find_map(|l| l.strip_prefix(&format!("#SBATCH --{key}=")))
                .unwrap_or_else(|| panic!("{script}: no #SBATCH --{key}="))
                .trim()
                .to_owned()
        };
        let array = sbatch("array");
        let (lo, hi) = array.split_once('-').expect("--array=0-K");
        let n = shell_number(&text, count_var);
        assert_eq!(
            (lo.parse::<u32>().ok(), hi.parse::<u32>().ok()),
            (Some(0), Some(n - 1)),
            "{script}: --array={array} does not give {count_var}={n} tasks 0..{n}"
        );
        assert!(
            sbatch("gres").starts_with("gpu:"),
            "{script}: no GPU request"
        );
        let part = format!("{part_flag} \"${{SLURM_ARRAY_TASK_ID}}/${{{count_var}}}\"");
        assert!(text.contains(&part), "{script}: no {part}");
    }
}

#[test]
fn the_kubernetes_job_is_indexed_with_a_gpu_a_shared_volume_and_our_image() {
    let docs = parse_documents(&read("k8s_animate.yaml"))
        .unwrap_or_else(|e| panic!("k8s_animate.yaml: {e}"));
    let kind = |d: &Node| d.get("kind").and_then(Node::str).map(str::to_owned);
    let of_kind = |k: &str| docs.iter().find(|d| kind(d).as_deref() == Some(k));
    let job = of_kind("Job").expect("a Job document");
    let s = |n: &Node, path: &[&str]| {
        n.at(path)
            .and_then(Node::str)
            .unwrap_or_else(|| panic!("no {}", path.join(".")))
            .to_owned()
    };
    assert_eq!(s(job, &["apiVersion"]), "batch/v1");
    assert_eq!(s(job, &["spec", "completionMode"]), "Indexed");
    let completions: u32 = s(job, &["spec", "completions"])
        .parse()
        .expect("completions");
    let pod = job
        .at(&["spec", "template", "spec"])
        .expect("a pod template");
    assert_eq!(s(pod, &["restartPolicy"]), "Never");
    let containers = pod
        .get("containers")
        .and_then(Node::seq)
        .expect("containers");
    let [c] = containers else {
        panic!("one container, got {}", containers.len())
    };
    let gpus: u32 = s(c, &["resources", "limits", "nvidia.com/gpu"])
        .parse()
        .expect("a number of GPUs");
    assert!(gpus >= 1);
    let command: Vec<&str> = c
        .get("command")
        .and_then(Node::seq)
        .expect("a command")
        .iter()
        .map(|n| n.str().expect("command words are strings"))
        .collect();
    let shell = command.last().expect("a shell line");
    let part = format!("--shard \"$JOB_COMPLETION_INDEX/{completions}\"");
    assert!(shell.contains(&part), "the command has no {part}: {shell}");

    // The output folder is on a volume every pod mounts: a claim that many nodes can write.
    let mount = c
        .get("volumeMounts")
        .and_then(Node::seq)
        .and_then(|m| m.first())
        .expect("a mount");
    let (volume, at) = (s(mount, &["name"]), s(mount, &["mountPath"]));
    assert!(
        shell.contains(&format!("-o {at}/")),
        "the frames do not go to the volume at {at}: {shell}"
    );
    let volumes = pod.get("volumes").and_then(Node::seq).expect("volumes");
    let v = volumes
        .iter()
        .find(|v| s(v, &["name"]) == volume)
        .expect("the mounted volume");
    let claim = s(v, &["persistentVolumeClaim", "claimName"]);
    let pvc = of_kind("PersistentVolumeClaim").expect("the claim in the same file");
    assert_eq!(s(pvc, &["metadata", "name"]), claim);
    let modes = pvc
        .at(&["spec", "accessModes"])
        .and_then(Node::seq)
        .expect("access modes");
    assert!(
        modes.iter().any(|m| m.str() == Some("ReadWriteMany")),
        "{modes:?}"
    );

    // The image is the one the Dockerfile beside the manifest builds, with the raypack binary.
    let dockerfile = read("Dockerfile");
    let tag = format!("-t {} ", s(c, &["image"]));
    assert!(
        dockerfile.contains("docker build -f assets/jobs/Dockerfile") && dockerfile.contains(&tag),
        "the Dockerfile does not say how to build {tag}"
    );
    assert!(dockerfile.contains("cargo build --release --locked -p raypack-cli"));
    assert!(dockerfile.contains("target/release/raypack /usr/local/bin/raypack"));
}

/// Every `raypack SUBCOMMAND ... --flag` in `text` (shell line continuations joined, each
/// command ending at `&&`, `|` or `;`, quotes and backticks around it ignored): subcommand
/// -> flags.
fn raypack_flags(text: &str, into: &mut BTreeMap<String, Vec<String>>) {
    let joined = text.replace("\\\n", " ");
    for line in joined.lines() {
        let words: Vec<&str> = line
            .split_whitespace()
            .map(|w| w.trim_start_matches(['(', '"', '`', '\'']))
            .collect();
        for (k, w) in words.iter().enumerate() {
            let (&"raypack", Some(sub)) = (w, words.get(k + 1)) else {
                continue;
            };
            if sub.is_empty() || !sub.chars().all(|c| c.is_ascii_lowercase()) {
                continue;
            }
            let flags = into.entry((*sub).to_owned()).or_default();
            for a in words[k + 2..]
                .iter()
                .take_while(|a| !["&&", "|", ";", "`"].contains(a))
            {
                if let Some(flag) = a.strip_prefix("--") {
                    let name = flag.split('=').next().unwrap_or(flag);
                    flags.push(format!("--{}", name.trim_matches(['"', '`'])));
                }
            }
        }
    }
}

#[test]
fn every_raypack_flag_the_job_files_use_exists() {
    let mut used = BTreeMap::new();
    for name in ["slurm_animate.sh", "slurm_still.sh", "k8s_animate.yaml"] {
        raypack_flags(&read(name), &mut used);
    }
    // The README's commands, not its prose.
    let readme = read("README.md");
    let mut fenced = false;
    let code: Vec<&str> = readme
        .lines()
        .filter(|l| {
            if l.starts_with("```") {
                fenced = !fenced;
                return false;
            }
            fenced
        })
        .collect();
    raypack_flags(&code.join("\n"), &mut used);
    for sub in ["animate", "render", "merge"] {
        assert!(
            used.contains_key(sub),
            "no `raypack {sub}` in the job files: {used:?}"
        );
    }
    assert!(
        used["animate"].contains(&"--shard".to_owned())
            && used["render"].contains(&"--tile".to_owned())
    );
    for (sub, flags) in &used {
        let o = Command::new(env!("CARGO_BIN_EXE_raypack"))
            .args([sub.as_str(), "--help"])
            .output()
            .expect("run raypack");
        assert!(
            o.status.success(),
            "raypack {sub} --help: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let help = String::from_utf8_lossy(&o.stdout);
        for flag in flags {
            let listed = help.match_indices(flag.as_str()).any(|(i, _)| {
                !help[i + flag.len()..].starts_with(|c: char| c.is_alphanumeric() || c == '-')
            });
            assert!(
                listed,
                "`raypack {sub}` has no {flag} (used in assets/jobs)"
            );
        }
    }
}

#[test]
fn the_flag_scan_reads_continued_lines_and_stops_at_the_next_command() {
    let mut used = BTreeMap::new();
    raypack_flags(
        "raypack animate a.glb \\\n  --shard \"$I/4\" --resume && raypack merge b*.exr -o c --x=1\n",
        &mut used,
    );
    assert_eq!(used["animate"], ["--shard", "--resume"]);
    assert_eq!(used["merge"], ["--x"]);
}
