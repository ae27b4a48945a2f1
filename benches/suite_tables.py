"""The tables of benches/summarize.py: one function per suite turns that suite's records into
the markdown of one view (README summary or RESULTS.md full table). Python 3 standard library only.
"""

import re
import statistics


# Realtime Ray Tracing on GPU with BVH-based Packet Traversal (Günther et al. 2007), results
# table, GeForce 8800 GTX, 1024²: FPS primary rays / with shading and shadows.
PAPER = {
    "conference": ("Conference", 16, 6.1),
    "soda": ("Soda Hall", 13.6, 5.7),
    "powerplant": ("Power Plant", 6.4, 2.9),
}

WARP_NAMES = {"cubql": "cuBQL", "sah": "SAH", "lbvh": "LBVH"}

# Kernels shown in the README's tables when they were run; RESULTS.md shows every kernel.
SUMMARY_KERNELS = ["plain", "single", "single+unchecked", "subgroup+unchecked", "wide+unchecked"]
PAPER_KERNELS = SUMMARY_KERNELS + ["packet"]


# ---------------------------------------------------------------------------------------------
# Formatting


def n0(x):
    return "—" if x is None else f"{x:,.0f}"


def rate(x):
    """A rate (Mrays/s, FPS): whole numbers from 100 up, else three significant digits or so."""
    if x is None:
        return "—"
    return f"{x:,.0f}" if abs(x) >= 100 else f"{x:.1f}" if abs(x) >= 10 else f"{x:.2f}"


def n1(x):
    return "—" if x is None else f"{x:,.1f}"


def n2(x):
    return "—" if x is None else f"{x:,.2f}"


def table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


def ok(r):
    return r.get("exit_code") == 0 and r.get("output") is not None


def status_cell(r):
    if r.get("output") is None:
        return f"failed (exit {r.get('exit_code')}, no output)"
    return f"exit {r.get('exit_code')}"


def passed(recs, rows):
    """(label, output) of each record that ran; a failed one becomes a status row in `rows`."""
    for r in recs:
        label = r["params"].get("label", r["_file"])
        if ok(r):
            yield label, r["output"]
        else:
            rows.append([label, status_cell(r)])


def header_line(recs, src):
    """Card, date, the command that made the records, and where they are."""
    r0 = recs[0]
    dates = sorted({r["date"] for r in recs})
    line = f"**{r0['card']}**, {' to '.join([dates[0], dates[-1]] if len(dates) > 1 else dates)}"
    invocations = []
    for r in recs:
        if r.get("invocation") and r["invocation"] not in invocations:
            invocations.append(r["invocation"])
    line += ". Made by " + " and ".join(f"`{i}`" for i in invocations)
    line += f"; records in [`{src.rstrip('/')}/`]({src})."
    failed = [r for r in recs if r.get("exit_code") != 0]
    if failed:
        line += " Exit status other than 0: " + ", ".join(
            f"`{r['_file']}` ({status_cell(r)})" for r in failed) + "."
    return line


def kernel_order(names):
    known = ["plain", "single", "subgroup", "packet", "wide"]
    def key(k):
        base = k.split("+")[0]
        base = "packet" if base.startswith("packet") else base
        return (known.index(base) if base in known else len(known), k.count("+"), k)
    return sorted(names, key=key)


def results_by(rec, ray_type):
    """kernel -> list of Mrays/s of one ray type, in run order (several with interleaved repeats)."""
    out = {}
    if not ok(rec) or not isinstance(rec["output"], dict):
        return out
    for r in rec["output"].get("results", []):
        if r["ray_type"] == ray_type:
            out.setdefault(r["kernel"], []).append(r)
    return out


# ---------------------------------------------------------------------------------------------
# peers


def peers_inputs(recs):
    inputs = {}
    for r in recs:
        p = r["params"]
        key = (p.get("kind", "?"), int(p.get("copies", 0)))
        inputs.setdefault(key, {})[p.get("tool", "raypack")] = r
    return sorted(inputs.items(), key=lambda kv: (kv[0][0] != "camera", kv[0][1]))


def warp_lines(rec):
    if rec is None or not isinstance(rec.get("output"), list):
        return {}
    return {l["constructor"]: l for l in rec["output"] if "mrays_per_s" in l}


def peers_view(recs, view):
    inputs = peers_inputs(recs)
    kernels = []
    builders = []
    for _, tools in inputs:
        for k in results_by(tools.get("raypack", {}), "primary"):
            if k not in kernels:
                kernels.append(k)
        for b in warp_lines(tools.get("warp")):
            if b not in builders:
                builders.append(b)
    kernels = kernel_order(kernels)
    shown = [k for k in kernels if view == "full" or k in SUMMARY_KERNELS]
    header = ["input", "triangles", "rays"]
    header += [f"Warp {WARP_NAMES.get(b, b)}" for b in builders]
    header += [f"raypack `{k}`" for k in shown]
    if builders:
        header += ["best raypack / best Warp"]
    header += ["hits raypack" + (" / Warp" if builders else "")]
    if view == "full":
        header += ["Σt raypack" + (" / Warp" if builders else ""), "mismatches vs CPU"]
    rows = []
    for (kind, copies), tools in inputs:
        rp = tools.get("raypack")
        res = results_by(rp, "primary") if rp else {}
        warp = warp_lines(tools.get("warp"))
        first = next((v[0] for v in res.values()), None)
        tris = rp["output"]["triangles"] if rp and ok(rp) else next((w["triangles"] for w in warp.values()), None)
        rays = first["rays"] if first else next((w["rays"] for w in warp.values()), None)
        row = [f"{kind}, copies {copies}", n0(tris), n0(rays)]
        for b in builders:
            w = warp.get(b)
            cell = rate(w["mrays_per_s"]) if w else "—"
            if w and view == "full":
                cell += f" ({n1(w['build_ms'])} ms build)"
            row.append(cell)
        best = max((v[0]["mrays_per_s"] for v in res.values()), default=None)
        for k in shown:
            v = res.get(k)
            cell = rate(v[0]["mrays_per_s"]) if v else ("—" if ok(rp or {}) else status_cell(rp or {}))
            row.append(f"**{cell}**" if v and v[0]["mrays_per_s"] == best else cell)
        wbest = max((w["mrays_per_s"] for w in warp.values()), default=None)
        if builders:
            row.append(f"{best / wbest:.2f}×" if best and wbest else "—")
        wb = max(warp.values(), key=lambda w: w["mrays_per_s"]) if warp else None
        hits = n0(first["hits"]) if first else "—"
        row.append(hits + (f" / {n0(wb['hits'])}" if wb else ""))
        if view == "full":
            st = f"{first['sum_t']:,.1f}" if first else "—"
            row.append(st + (f" / {wb['sum_t']:,.1f}" if wb else ""))
            row.append(n0(max((x["mismatches_vs_cpu"] for v in res.values() for x in v), default=None)))
        rows.append(row)
    note = ("Mrays/s, closest hit, 1 ray per pixel (camera) or per random origin; raypack: GPU "
            "timestamps around the kernel, median of the bench's repeats after its warm-up; "
            "Warp: `benches/peers/warp.py`, ≥ 0.5 s of launches, then the median of 30 launches "
            "timed with CUDA events. Best raypack kernel in bold.")
    if builders:
        wb_any = next((l for _, t in inputs for l in warp_lines(t.get("warp")).values()), None)
        if wb_any and wb_any.get("version"):
            note += f" Warp {wb_any['version']}."
    return note + "\n\n" + table(header, rows)


# ---------------------------------------------------------------------------------------------
# paper


def frames_of(rec):
    if not ok(rec):
        return {}
    return {(f["kernel"], f["shading"]): f for f in rec["output"].get("frames", [])}


def fps(f):
    if f is None:
        return None
    return f["fps_gpu"] if f.get("fps_gpu") is not None else f["fps_wall"]


def paper_view(recs, view):
    kernels = []
    for r in recs:
        for (k, _) in frames_of(r):
            if k not in kernels:
                kernels.append(k)
    kernels = kernel_order(kernels)
    shown = [k for k in kernels if view == "full" or k in PAPER_KERNELS]
    header = ["scene", "triangles", "hit share"] + [f"`{k}` primary / shaded" for k in shown]
    header.append("paper (8800 GTX) primary / shaded")
    if view == "full":
        header += ["GPU B/tri", "build ms"]
    rows = []
    timing = set()
    for r in recs:
        p = r["params"]
        fr = frames_of(r)
        out = r["output"] if ok(r) else {}
        hit = next((f["hit_fraction"] for f in fr.values()), None)
        row = [p.get("label", r["_file"]), n0(out.get("triangles")), n2(hit)]
        for k in shown:
            a, b = fps(fr.get((k, "primary"))), fps(fr.get((k, "shaded")))
            row.append(f"{rate(a)} / {rate(b)}" if fr else status_cell(r))
        ref = PAPER.get(p.get("paper", ""))
        row.append(f"{ref[0]}: {ref[1]} / {ref[2]}" if ref else "—")
        if view == "full":
            row += [n1(out.get("bytes_per_triangle")), n0(out.get("build_ms"))]
        rows.append(row)
        if out.get("timing"):
            timing.add(out["timing"])
        if any(f.get("fps_gpu") is None for f in fr.values()):
            timing.add("wall clock where the device has no timestamps")
    note = (f"Frames per second at {recs[0]['params'].get('size', '?')}², framed to fill the image: "
            "`primary` = eye-light shading of the primary hits, `shaded` = Lambert with one hard "
            f"shadow ray per hit pixel; {', '.join(sorted(timing)) or 'GPU timestamps'} around the "
            "whole frame, median of the bench's repeats. The paper's figures are its own (2007, "
            "its scenes; the generated scenes have its triangle counts).")
    text = note + "\n\n" + table(header, rows)
    if view == "full":
        text += "\n\nTrace only (`raypack bench`, same runs), Mrays/s primary / shadow:\n\n"
        rk = kernel_order({k for r in recs for k in results_by(r, "primary")})
        rrows = []
        for r in recs:
            pr, sh = results_by(r, "primary"), results_by(r, "shadow")
            cells = []
            for k in rk:
                a = pr.get(k, [{}])[0].get("mrays_per_s")
                b = sh.get(k, [{}])[0].get("mrays_per_s")
                cells.append(f"{rate(a)} / {rate(b)}")
            bad = max((x["mismatches_vs_cpu"] for v in list(pr.values()) + list(sh.values()) for x in v),
                      default=None)
            rrows.append([r["params"].get("label", r["_file"])] + cells + [n0(bad)])
        text += table(["scene"] + [f"`{k}`" for k in rk] + ["mismatches vs CPU"], rrows)
    return text


# ---------------------------------------------------------------------------------------------
# scale


def spread(vals):
    m = statistics.median(vals)
    if len(vals) == 1:
        return rate(m)
    return f"{rate(m)} ({rate(min(vals))}–{rate(max(vals))})"


def scale_view(recs, view):
    kernels = kernel_order({k for r in recs for k in results_by(r, "primary")})
    header = ["triangles", "GPU MB (BVH + triangles)", "GPU B/tri", "build ms"]
    header += [f"`{k}` primary / shadow Mrays/s" for k in kernels]
    rows = []
    repeats = set()
    for r in recs:
        out = r["output"] if ok(r) else {}
        label = n0(out.get("triangles")) if out else r["params"].get("tris", "?")
        if r.get("variant"):
            label += f", `{r['params'].get('extra', r['variant'])}`"
        pr, sh = results_by(r, "primary"), results_by(r, "shadow")
        row = [label, *layout_bytes(out, pr), n0(out.get("build_ms"))]
        for k in kernels:
            a = [x["mrays_per_s"] for x in pr.get(k, [])]
            b = [x["mrays_per_s"] for x in sh.get(k, [])]
            repeats.add(len(a))
            if not a:
                row.append(status_cell(r) if not ok(r) else "—")
            elif view == "full":
                row.append(f"{spread(a)} / {spread(b) if b else '—'}")
            else:
                row.append(f"{rate(statistics.median(a))} / {rate(statistics.median(b)) if b else '—'}")
        rows.append(row)
    reps = "/".join(str(n) for n in sorted(repeats - {0})) or "?"
    note = (f"`gen:copies` of the bunny, framed to fill {recs[0]['params'].get('size', '?')}²; Mrays/s are the median of {reps} "
            "repeats run round-robin over the kernels in one process (each repeat itself the median "
            "of the bench's timed runs)" + ("; min–max in brackets" if view == "full" else "") +
            ". GPU bytes = the nodes and triangles of the layout the kernels read: 32-byte binary "
            "nodes and 48-byte triangles, or with `--indexed` 16-byte index records and shared "
            "vertices; `cwbvh`: 80-byte compressed 8-wide nodes (binary / `cwbvh` where both "
            "ran); build = the default builder on all host cores.")
    return note + "\n\n" + table(header, rows)


def layout_bytes(out, by_kernel):
    """The GPU MB and B/triangle cells of a scale record: the binary layout's, the compressed
    wide BVH's when only `cwbvh` kernels ran, both (binary / cwbvh) when both did."""
    if not out:
        return ["—", "—"]
    binary = (n0(out.get("gpu_bytes", 0) / 1e6), n1(out.get("bytes_per_triangle")))
    if out.get("cwbvh_gpu_bytes") is None:
        return list(binary)
    cw = (n0(out["cwbvh_gpu_bytes"] / 1e6), n1(out.get("cwbvh_bytes_per_triangle")))
    if all(k.startswith("cwbvh") for k in by_kernel):
        return list(cw)
    return [f"{binary[0]} / {cw[0]}", f"{binary[1]} / {cw[1]}"]


# ---------------------------------------------------------------------------------------------
# build


def build_view(recs, view):
    rows = []
    for r in recs:
        out = r["output"] if ok(r) else None
        if not out:
            rows.append([r["params"].get("label", r["_file"]), status_cell(r)])
            continue
        b = {(x["name"], x["threads"]): x for x in out["builders"]}
        one = lambda n: b.get((n, 1), {})
        multi = [x for x in out["builders"] if x["name"] == "binned-3d-sweep" and x["threads"] > 1]
        label = r["params"].get("label") or out["scene"]
        if view == "summary":
            m = f"{n1(multi[0]['build_ms'])} ({multi[0]['threads']} thr)" if multi else "—"
            f, md, h = one("obvhs-ploc-fastest"), one("obvhs-ploc-medium"), one("binned-3d-sweep")
            rows.append([label, n0(out["triangles"]), n1(one("sweep-sah").get("build_ms")),
                         n1(one("binned-1d").get("build_ms")), f"{n1(one('binned-1d').get('quality_pct'))} %",
                         n1(one("binned-3d").get("build_ms")), f"{n1(one('binned-3d').get('quality_pct'))} %",
                         n1(h.get("build_ms")), f"{n1(h.get('quality_pct'))} %", m,
                         f"{n1(f.get('build_ms'))} / {n1(f.get('quality_pct'))} %",
                         f"{n1(md.get('build_ms'))} / {n1(md.get('quality_pct'))} %"])
        else:
            names = ["sweep-sah", "binned-1d", "binned-3d", "binned-3d-sweep", "obvhs-ploc-fastest",
                     "obvhs-ploc-medium"]
            cells = [f"{n1(one(n).get('build_ms_min'))} / {one(n).get('sah_cost', 0):.2f} / {one(n).get('depth', '—')}"
                     for n in names]
            rows.append([label, n0(out["triangles"])] + cells)
    if view == "summary":
        header = ["scene", "tris", "exact SAH ms", "1D ms", "1D quality", "3D ms", "3D quality",
                  "**default** (3D + sweep) ms", "**default quality**", "default ms, all threads",
                  "obvhs fastest ms / quality", "obvhs medium ms / quality"]
        reps = {}
        for r in recs:
            m = re.search(r"--repeats (\d+)", r["command"])
            reps.setdefault(m.group(1) if m else "?", []).append(r["params"].get("label", r["_file"]))
        common = max(reps, key=lambda k: len(reps[k]))
        runs = f"median of {common} runs" + "".join(
            f" ({k} for {'; '.join(v)})" for k, v in reps.items() if k != common)
        note = (f"Build time = triangles in memory → finished tree, one thread unless marked, "
                f"{runs}. Quality = SAH "
                "cost of the exact sweep's tree ÷ the builder's, C_trav = C_isect = 1; obvhs's "
                "trees costed with the same formula.")
    else:
        header = ["scene", "tris"] + [f"{n}: best ms / SAH / depth" for n in
                                      ["exact SAH", "1D", "3D", "default", "obvhs fastest", "obvhs medium"]]
        note = "Best of the repeats (the least disturbed by other load), SAH cost and tree depth."
    return note + "\n\n" + table(header, rows)


# ---------------------------------------------------------------------------------------------
# anim


def anim_view(recs, view, src):
    cmp_rows, render = [], None
    for r in recs:
        if r["params"].get("view") == "render":
            render = r
            continue
        label = r["params"].get("label", r["_file"])
        plot = r["params"].get("plot")
        if plot:
            label = f"[{label}]({src.rstrip('/')}/{plot})"
        if not ok(r):
            cmp_rows.append([label, status_cell(r)])
            continue
        v = r["output"]
        c = v["comparison"]
        f, u = c["mean_frame_ms"], c["mean_update_bvh_ms"]
        cmp_rows.append([label, n0(v["triangles"]), v["frames_per_run"],
                         f"{f['refit']:.2f} / {f['rebuild']:.2f} / {f['auto']:.2f}",
                         f"{u['refit']:.2f} / {u['rebuild']:.2f} / {u['auto']:.2f}",
                         f"{c['sah_drift_max_pct']:.1f} % / {c['sah_drift_mean_pct']:.1f} %",
                         f"{c['auto_rebuilds']} of {v['frames_per_run']}"])
    first = next((r["output"] for r in recs if ok(r)), {})
    note = (f"Refit, rebuild and auto (rebuild when the refitted SAH exceeds 1.2 × the cost at the "
            f"last rebuild) on the same frames: posing + BVH update, no rendering; builder "
            f"{first.get('builder', '?')}. Drift = refitted SAH ÷ rebuilt SAH at the same frame − 1.")
    text = note + "\n\n" + table(
        ["scene", "tris", "frames", "mean frame ms: refit / rebuild / auto",
         "mean BVH update ms: refit / rebuild / auto", "refit SAH drift over rebuild, max / mean",
         "auto rebuilds"], cmp_rows)
    if render is not None and ok(render):
        v = render["output"]
        text += (f"\n\nRendered on the CPU ({v['width']}x{v['height']}, {v['frames_per_run']} frames, "
                 "eye light), mean ms per frame:\n\n")
        rrows = []
        for run in v["runs"]:
            s = run["summary"]
            sah = sum(fr["sah_cost"] for fr in run["frames"]) / max(1, len(run["frames"]))
            rrows.append([run["update"], f"{s['sample_ms']['mean']:.2f}", f"{s['update_bvh_ms']['mean']:.2f}",
                          f"{s['trace_shade_ms']['mean']:.2f}", f"{s['write_ms']['mean']:.2f}",
                          f"{s['total_ms']['mean']:.2f}", f"{sah:.2f}"])
        text += table(["update", "sample", "update BVH", "trace + shade", "write PNG", "total", "SAH mean"], rrows)
    return text


# ---------------------------------------------------------------------------------------------
# instances


def instances_view(recs, view):
    rows = []
    for label, v in passed(recs, rows):
        res = {(x["layout"], x["ray_type"]): x for x in v["results"]}
        cells = []
        for t in ("primary", "shadow", "diffuse"):
            a, b = res.get(("flattened", t)), res.get(("instanced", t))
            cell = f"{rate(a['mrays_per_s']) if a else '—'} / {rate(b['mrays_per_s']) if b else '—'}"
            if view == "full" and a and b:
                cell += f" ({a['mismatches_vs_cpu']} / {b['mismatches_vs_cpu']} bad, {b['edge_or_coincident']} edge)"
            cells.append(cell)
        kinds = {k["kind"]: k for k in v["update"]["kinds"]}
        rf, rb = kinds.get("refit"), kinds.get("rebuild")
        upd = f"{n2(rf['median_ms']) if rf else '—'} / {n2(rb['median_ms']) if rb else '—'}"
        fl, ins = v["flattened"], v["instanced"]
        row = [label, f"{n0(v['placed_triangles'])} / {n0(v['unique_triangles'])}", n0(v["instances"]),
               f"{n1(fl['gpu_bytes'] / 1e6)} / {n1(ins['gpu_bytes'] / 1e6)}"] + cells + [upd]
        if view == "full":
            row += [f"{n0(fl['build_ms'])} / {n0(ins['build_ms'])}",
                    f"{n2(rf['cpu_median_ms']) if rf else '—'} / {n2(rb['cpu_median_ms']) if rb else '—'}",
                    f"{v['update']['check_mismatches']} of {n0(v['update']['check_rays'])}"]
        rows.append(row)
    header = ["scene", "triangles placed / stored", "instances", "GPU MB flattened / instanced",
              "primary Mrays/s flat / inst", "shadow", "diffuse", "top-level update ms refit / rebuild"]
    if view == "full":
        header += ["build ms flat / inst", "update CPU ms refit / rebuild", "moved frames: rays differing"]
    first = next((r["output"] for r in recs if ok(r)), {})
    frames = first.get("update", {}).get("frames", "?")
    note = (f"`raypack bench --instanced` at {recs[0]['params'].get('size', '?')}², framed to fill: "
            "the same rays through the flattened scene (one tree over every placed triangle) and "
            "through the two-level one (a tree per mesh, a top level over the instances), both with "
            f"the `single` kernel ({first.get('timing', 'GPU timestamps')}, median of the bench's "
            "repeats); shadow and diffuse rays start at the primary hits. Every answer is checked "
            "against the flattened CPU reference. Top-level update = new transforms of every "
            "instance (each turning about its own centre), the top level refitted or rebuilt and "
            f"uploaded, waited for; median of {frames} frames.")
    return note + "\n\n" + table(header, rows)


def path_view(recs, view):
    rows = []
    for label, v in passed(recs, rows):
        for x in v["path"]:
            ms = x["gpu_ms"] if x["gpu_ms"] is not None else x["wall_ms"]
            row = [label, n0(v["triangles"]), x["kernel"], n1(x["samples_per_s"] / 1e6),
                   rate(x["mrays_per_s"]), n2(x["rays_per_sample"]), n2(ms)]
            if view == "full":
                row += [n2(x["wall_ms"]), n0(x["rays"])]
            rows.append(row)
    header = ["scene", "triangles", "kernel", "Msamples/s", "Mrays/s, all bounces", "rays / sample",
              "ms / frame"]
    if view == "full":
        header += ["wall ms / frame", "rays / frame"]
    first = next((r["output"] for r in recs if ok(r)), {})
    note = (f"`raypack bench --path` at {first.get('width', '?')}², {first.get('spp', '?')} spp, at "
            f"most {first.get('max_bounces', '?')} bounces: whole path-traced frames "
            f"({first.get('timing', 'GPU timestamps')}, median of the bench's repeats after its "
            "warm-up, no read-back). Rays = camera, path and shadow rays of live paths, counted on "
            "the GPU (finished lanes' empty rays are not counted).")
    return note + "\n\n" + table(header, rows)


VIEWS = {"peers": ("summary", "full"), "paper": ("summary", "full"), "scale": ("memory", "full"),
         "build": ("summary", "full"), "anim": ("full",), "instances": ("summary", "full"),
         "path": ("summary", "full")}




def view(suite, name, recs, src):
    """The markdown of one view of a suite's records (`src`: their folder as the document names it)."""
    if suite == "peers":
        body = peers_view(recs, name)
    elif suite == "paper":
        body = paper_view(recs, name)
    elif suite == "scale":
        body = scale_view(recs, name)
    elif suite == "build":
        body = build_view(recs, name)
    elif suite == "instances":
        body = instances_view(recs, name)
    elif suite == "path":
        body = path_view(recs, name)
    else:
        body = anim_view(recs, name, src)
    return header_line(recs, src) + "\n\n" + body + "\n"
