#!/usr/bin/env python3
"""The house rules of the repository, checked from the source text (scripts/checks/10-structure.sh):

1. no import circles between the files of a crate: an edge runs from a file to the file of
   every module it names through `use crate::...`, `use super::...`, `use self::...` or a
   `crate::a::b` path in code; an edge from a module to one of its own descendants is
   containment (it declares them), not an import, and is left out;
2. no file in a crate's src/ over MAX_LINES lines, except those in LONG_FILES with the reason;
3. no citation of files outside the repository: an upper-case Markdown file name that
   no file of the repository has, or a `../` path whose folder is neither a top-level folder of
   the repository nor one beside the citing file; docs/design.md and docs/model.md hold the
   facts of the project's starting documents;
4. no Markdown link to a file of the repository that does not exist (a file moved or split).

usage: structure.py [ROOT]      prints what it found; exit 1 when a rule is broken
"""
import pathlib
import re
import sys

MAX_LINES = 600
# path -> why it stays one room
LONG_FILES = {
    "io-drivers/src/cannelloni.rs": "the cannelloni wire format and its malformed-packet counters: one format",
}
CRATES = ["pneumatics", "plant-emulator", "io-drivers", "realtime", "shm-schema", "daemon",
          "logger", "supervisor", "tests", "testkit", "testpub", "cli", "bridge"]
DOC_NAME = re.compile(r"\b([A-Z][A-Z0-9_-]*\.md)\b")
UP_PATH = re.compile(r"((?:\.\./)+)([A-Za-z0-9_][\w.-]*)")


def outside_citations(root: pathlib.Path, path: pathlib.Path, line: str, doc_names: set):
    """The citations in `line` of `path` that point outside the repository."""
    found = [name for name in DOC_NAME.findall(line) if name not in doc_names]
    top = {entry.name for entry in root.iterdir()} | {"target"}
    for ups, folder in UP_PATH.findall(line):
        beside = (path.parent / ups / folder).resolve()
        inside = beside == root or root in beside.parents
        if folder not in top and not (inside and beside.exists()):
            found.append(ups + folder)
    return found


def module_of(src: pathlib.Path, path: pathlib.Path):
    """The module path (tuple) of a file under src/, and its root ('lib' or 'bin:NAME')."""
    rel = path.relative_to(src).with_suffix("")
    parts = list(rel.parts)
    root = "lib"
    if parts[0] == "bin":
        root = "bin:" + parts[1]
        parts = parts[2:]
        if parts and parts[-1] == "main":
            parts = parts[:-1]
    elif parts == ["main"]:
        root, parts = "bin:main", []
    if parts and parts[-1] in ("mod", "lib"):
        parts = parts[:-1]
    return root, tuple(parts)


def expand_use(text: str):
    """`a::{b::C, d}` -> ['a::b::C', 'a::d'] (nested braces too)."""
    text = text.strip()
    if "{" not in text:
        return [text]
    prefix, rest = text.split("{", 1)
    inner = rest[: rest.rfind("}")]
    items, depth, current = [], 0, ""
    for ch in inner:
        if ch == "," and depth == 0:
            items.append(current)
            current = ""
            continue
        depth += ch == "{"
        depth -= ch == "}"
        current += ch
    items.append(current)
    out = []
    for item in items:
        if item.strip():
            out.extend(prefix + sub for sub in expand_use(item))
    return out


def strip_comments(text: str) -> str:
    text = re.sub(r"/\*.*?\*/", "", text, flags=re.S)
    return "\n".join(line.split("//", 1)[0] for line in text.splitlines())


def crate_edges(src: pathlib.Path):
    files = sorted(p for p in src.rglob("*.rs"))
    modules = {}
    for path in files:
        modules[module_of(src, path)] = path
    edges = {}
    for path in files:
        root, me = module_of(src, path)
        code = strip_comments(path.read_text(errors="replace"))
        paths = []
        for statement in re.findall(r"\buse\s+([^;]+);", code):
            for used in expand_use(statement.replace("\n", " ")):
                paths.append(used.split(" as ")[0].strip())
        paths += re.findall(r"\bcrate(?:::\w+)+", code)
        targets = set()
        for used in paths:
            parts = [p for p in re.split(r"\s*::\s*", used) if p]
            if not parts:
                continue
            if parts[0] == "crate":
                base, parts = (), parts[1:]
            elif parts[0] in ("super", "self"):
                is_mod_file = path.name in ("mod.rs", "lib.rs", "main.rs")
                base = me
                while parts and parts[0] in ("super", "self"):
                    if parts[0] == "super":
                        base = base[:-1]
                    parts = parts[1:]
                del is_mod_file
            else:
                continue
            # the longest module prefix named
            target = base
            for part in parts:
                if (root, target + (part,)) in modules:
                    target = target + (part,)
                else:
                    break
            if target != me and target[: len(me)] != me:  # descendants: containment
                targets.add((root, target))
        edges[(root, me)] = {t for t in targets if t in modules}
    return modules, edges


def cycles(edges):
    """Strongly connected components with more than one node (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                out.append(component)

    sys.setrecursionlimit(10000)
    for v in list(edges):
        if v not in index:
            visit(v)
    return out


def main():
    root = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else ".").resolve()
    broken = 0
    circle_count = 0
    for crate in CRATES:
        src = root / crate / "src"
        if not src.is_dir():
            continue
        modules, edges = crate_edges(src)
        for component in cycles(edges):
            circle_count += 1
            names = sorted(str(modules[m].relative_to(root)) for m in component)
            print(f"import circle in {crate}: {' <-> '.join(names)}")
    print(f"import circles: {circle_count}")
    broken += circle_count > 0

    long_files = []
    for crate in CRATES:
        for path in sorted((root / crate / "src").rglob("*.rs")):
            rel = str(path.relative_to(root))
            lines = sum(1 for _ in path.open(errors="replace"))
            if lines > MAX_LINES:
                if rel in LONG_FILES:
                    print(f"long file kept as one room: {rel} ({lines} lines): {LONG_FILES[rel]}")
                else:
                    long_files.append(f"{rel} ({lines} lines)")
    for entry in long_files:
        print(f"file over {MAX_LINES} lines in src/: {entry}")
    print(f"files over {MAX_LINES} lines in src/ (not excused): {len(long_files)}")
    broken += bool(long_files)

    outside = []
    files = [p for p in sorted(root.rglob("*"))
             if p.is_file() and p.relative_to(root).parts[0] not in ("target", ".git")]
    doc_names = {p.name for p in files if p.suffix == ".md"}
    for path in files:
        if path.suffix not in (".rs", ".md", ".toml", ".sh", ".py"):
            continue
        rel = path.relative_to(root)
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            for cited in outside_citations(root, path, line, doc_names):
                outside.append(f"{rel}:{number}: {cited}: {line.strip()[:100]}")
    for entry in outside:
        print(f"cites a file outside the repository: {entry}")
    print(f"citations outside the repository: {len(outside)}")
    broken += bool(outside)

    dead = []
    for path in files:
        if path.suffix != ".md":
            continue
        for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
            for link in re.findall(r"\]\(([^)\s]+)\)", line):
                if re.match(r"^[a-z]+:", link) or link.startswith("#"):
                    continue
                target = (path.parent / link.split("#")[0]).resolve()
                if not target.exists():
                    dead.append(f"{path.relative_to(root)}:{number}: {link}")
    for entry in dead:
        print(f"link to a missing file: {entry}")
    print(f"links to missing files in the docs: {len(dead)}")
    broken += bool(dead)
    return 1 if broken else 0


if __name__ == "__main__":
    sys.exit(main())
