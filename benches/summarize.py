#!/usr/bin/env python3
"""The one summariser of benches/run.sh (Python 3 standard library only; the tables themselves
are made by suite_tables.py beside it).

  summarize.py record --out FILE --suite S [--param K=V]... [--subst PATH=NAME]... --rc N --wall-ms MS
                      (--stdout FILE | --file FILE) [--card C] [--invocation CMD] -- COMMAND...
      wraps one command's JSON output as a record: suite, parameters, card, date, the exact
      command (paths replaced by the names run.sh documents), exit code and the output itself.
  summarize.py clean RUNDIR --suite S [--variant V]
      removes a suite's records (and plots) from a run folder before the suite runs again.
  summarize.py tables RUNDIR [--suite S] --docs FILE...
      regenerates every table region of the suite(s) found in RUNDIR in the given documents.
  summarize.py check [--suite S] FILE...
      regenerates every region from the records it names and fails if the document differs.
  summarize.py print RUNDIR --suite S --view V
      prints one table.

A table region is
    <!-- suite:NAME view:VIEW from:FOLDER -->
    ...generated...
    <!-- /suite:NAME -->
where FOLDER (relative to the document) holds the records; a region without from: says how to
fill it. Views: peers summary|full, paper summary|full, scale memory|full, build summary|full,
anim full, instances summary|full, path summary|full.
"""

import argparse
import datetime
import glob
import json
import os
import re
import sys

sys.dont_write_bytecode = True  # no __pycache__ beside the scripts
import suite_tables  # noqa: E402 (the views, one function per suite)

SUITES = ("peers", "paper", "scale", "build", "anim", "instances", "path")

REGION = re.compile(
    r"<!-- suite:(?P<suite>\w+) view:(?P<view>\w+)(?: from:(?P<src>\S+))? -->\n"
    r"(?P<body>.*?)<!-- /suite:(?P=suite) -->",
    re.S,
)

# The command that fills each suite's tables (the README names the scenes' origins).
FILL = {
    "peers": "benches/run.sh --suite peers --bin PATH --out benches/results --scenes DIR --warp",
    "paper": "benches/run.sh --suite paper --bin PATH --out benches/results --scenes DIR",
    "scale": "benches/run.sh --suite scale --bin PATH --out benches/results --scenes DIR",
    "build": "benches/run.sh --suite build --bin PATH --out benches/results --scenes DIR",
    "anim": "benches/run.sh --suite anim --bin PATH --out benches/results --scenes DIR",
    "instances": "benches/run.sh --suite instances --bin PATH --out benches/results --scenes DIR",
    "path": "benches/run.sh --suite path --bin PATH --out benches/results --scenes DIR",
}

def fail(msg):
    print(f"summarize.py: {msg}", file=sys.stderr)
    sys.exit(1)


# ---------------------------------------------------------------------------------------------
# Records


def substitute(value, subst):
    """Replaces machine paths by their documented names in every string of a JSON value."""
    if isinstance(value, str):
        for path, name in subst:
            value = value.replace(path, name)
        return value
    if isinstance(value, list):
        return [substitute(v, subst) for v in value]
    if isinstance(value, dict):
        return {k: substitute(v, subst) for k, v in value.items()}
    return value


def parse_output(text):
    """One JSON document, or the JSON object lines among other printed lines (a list); None if
    there is neither."""
    text = text.strip()
    if not text:
        return None
    try:
        return json.loads(text)
    except ValueError:
        pass
    lines = []
    for line in text.splitlines():
        try:
            v = json.loads(line)
        except ValueError:
            continue
        if isinstance(v, dict):
            lines.append(v)
    return lines or None


def shell_word(w):
    return w if re.fullmatch(r"[\w@%+=:,./$-]+", w) else "'" + w.replace("'", "'\\''") + "'"


def cmd_record(a):
    subst = []
    for s in a.subst:
        path, _, name = s.partition("=")
        if path:
            subst.append((path, name))
    # Longest path first, so that a folder inside another is named by the inner one.
    subst.sort(key=lambda p: -len(p[0]))
    src = a.stdout or a.file
    text = open(src, encoding="utf-8", errors="replace").read() if src and os.path.exists(src) else ""
    output = parse_output(text)
    params = {}
    for p in a.param:
        k, _, v = p.partition("=")
        params[k] = v
    rec = {
        "suite": a.suite,
        "variant": params.pop("variant", ""),
        "params": params,
        "card": a.card,
        "date": datetime.date.today().isoformat(),
        "invocation": a.invocation,
        "command": " ".join(shell_word(w) for w in a.command),
        "exit_code": a.rc,
        "wall_s": a.wall_ms / 1e3,
        "output": output,
    }
    if a.stderr and os.path.exists(a.stderr) and (a.rc != 0 or output is None):
        lines = open(a.stderr, encoding="utf-8", errors="replace").read().splitlines()
        rec["stderr_tail"] = lines[-20:]
    rec = substitute(rec, subst)
    with open(a.out, "w", encoding="utf-8") as f:
        json.dump(rec, f, indent=1, ensure_ascii=False)
        f.write("\n")


def load_records(folder, suite=None):
    recs = []
    for path in sorted(glob.glob(os.path.join(folder, "*.json"))):
        try:
            r = json.load(open(path, encoding="utf-8"))
        except ValueError:
            continue
        if isinstance(r, dict) and r.get("suite") in SUITES and (suite is None or r["suite"] == suite):
            r["_file"] = os.path.basename(path)
            recs.append(r)
    recs.sort(key=lambda r: (float(r["params"].get("order", 0)), r["_file"]))
    return recs


def cmd_clean(a):
    for r in load_records(a.rundir, a.suite):
        if r.get("variant", "") == a.variant:
            os.remove(os.path.join(a.rundir, r["_file"]))
            for plot in r["params"].get("plot", "").split():
                p = os.path.join(a.rundir, plot)
                if os.path.exists(p):
                    os.remove(p)


def render(suite, view, folder, src):
    """The region's body: the table of the records in `folder` (named `src` in the document)."""
    if view not in suite_tables.VIEWS.get(suite, ()):
        fail(f"suite {suite} has no view '{view}' (views: {', '.join(suite_tables.VIEWS.get(suite, ()))})")
    if folder is None:
        return f"*Not measured yet: `{FILL[suite]}` fills this table.*\n"
    recs = load_records(folder, suite)
    if not recs:
        return None
    return suite_tables.view(suite, view, recs, src)


def regenerate(doc_path, text, override=None, only=None):
    """The document with its regions regenerated (those of the suites in `only`, if given);
    `override` maps a suite to a new run folder. Returns (text, [problems])."""
    base = os.path.dirname(os.path.abspath(doc_path))
    problems = []

    def repl(m):
        suite, view, src = m["suite"], m["view"], m["src"]
        if only and suite not in only:
            return m.group(0)
        if override and suite in override:
            src = os.path.relpath(override[suite], base).replace(os.sep, "/") + "/"
        folder = os.path.join(base, src) if src else None
        body = render(suite, view, folder, src)
        if body is None:
            problems.append(f"{doc_path}: suite:{suite} view:{view}: no {suite} records in {src}")
            return m.group(0)
        opening = f"<!-- suite:{suite} view:{view}" + (f" from:{src}" if src else "") + " -->"
        return f"{opening}\n{body}<!-- /suite:{suite} -->"

    return REGION.sub(repl, text), problems


def cmd_tables(a):
    found = {r["suite"] for r in load_records(a.rundir)}
    suites = [a.suite] if a.suite else sorted(found)
    if not suites or (a.suite and a.suite not in found):
        fail(f"no records{' of ' + a.suite if a.suite else ''} in {a.rundir}")
    override = {s: os.path.abspath(a.rundir) for s in suites}
    bad = []
    for doc in a.docs:
        text = open(doc, encoding="utf-8").read()
        names = {m["suite"] for m in REGION.finditer(text)}
        new, problems = regenerate(doc, text, {s: p for s, p in override.items() if s in names},
                                   only=set(suites))
        bad += problems
        if new != text:
            open(doc, "w", encoding="utf-8").write(new)
        for m in REGION.finditer(new):
            if m["suite"] in suites:
                print(f"--- {doc}: suite:{m['suite']} view:{m['view']}\n{m['body']}")
    if bad:
        fail("\n".join(bad))


def cmd_check(a):
    bad = []
    regions = 0
    for doc in a.docs:
        text = open(doc, encoding="utf-8").read()
        regions += sum(1 for m in REGION.finditer(text) if not a.suite or m["suite"] == a.suite)
        new, problems = regenerate(doc, text, only={a.suite} if a.suite else None)
        bad += problems
        if new != text:
            old_regions = {(m["suite"], m["view"]): m["body"] for m in REGION.finditer(text)}
            for m in REGION.finditer(new):
                if old_regions.get((m["suite"], m["view"])) != m["body"]:
                    bad.append(f"{doc}: suite:{m['suite']} view:{m['view']} differs from what its "
                               f"records give (regenerate: benches/summarize.py tables FOLDER --docs {doc})")
    if bad:
        fail("\n".join(bad))
    print(f"{regions} table region(s) in {len(a.docs)} document(s) match their records")


def cmd_print(a):
    src = a.rundir.rstrip("/") + "/"
    body = render(a.suite, a.view, a.rundir, src)
    if body is None:
        fail(f"no {a.suite} records in {a.rundir}")
    print(body)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("record")
    r.add_argument("--out", required=True)
    r.add_argument("--suite", required=True, choices=SUITES)
    r.add_argument("--param", action="append", default=[])
    r.add_argument("--subst", action="append", default=[])
    r.add_argument("--rc", type=int, required=True)
    r.add_argument("--wall-ms", type=int, required=True)
    r.add_argument("--stdout")
    r.add_argument("--file")
    r.add_argument("--stderr")
    r.add_argument("--card", default="")
    r.add_argument("--invocation", default="")
    r.add_argument("command", nargs="+")
    c = sub.add_parser("clean")
    c.add_argument("rundir")
    c.add_argument("--suite", required=True, choices=SUITES)
    c.add_argument("--variant", default="")
    t = sub.add_parser("tables")
    t.add_argument("rundir")
    t.add_argument("--suite", choices=SUITES)
    t.add_argument("--docs", nargs="+", required=True)
    k = sub.add_parser("check")
    k.add_argument("docs", nargs="+")
    k.add_argument("--suite", choices=SUITES, help="check only this suite's regions")
    p = sub.add_parser("print")
    p.add_argument("rundir")
    p.add_argument("--suite", required=True, choices=SUITES)
    p.add_argument("--view", required=True)
    a = ap.parse_args()
    {"record": cmd_record, "clean": cmd_clean, "tables": cmd_tables, "check": cmd_check,
     "print": cmd_print}[a.cmd](a)


if __name__ == "__main__":
    main()
