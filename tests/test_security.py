"""Security (issue 11): the runtime never unpickles or runs code taken from data, and the
service runs as an unprivileged user. (The mutual-TLS / ACL router that refuses an
unauthorised publisher and a client without a certificate: tests/edge/publish/
test_deploy_tls_acl.py.)"""

from __future__ import annotations

import ast
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]

#: Calls that turn bytes into code or arbitrary objects.
_FORBIDDEN_CALLS = {
    ("pickle", "load"), ("pickle", "loads"), ("pickle", "Unpickler"), ("marshal", "loads"),
    ("marshal", "load"), ("yaml", "load"), ("yaml", "unsafe_load"), ("yaml", "full_load"),
    ("torch", "load"), ("dill", "load"), ("dill", "loads"), ("joblib", "load"),
    ("shelve", "open"), ("importlib", "import_module"),
}
_FORBIDDEN_NAMES = {"eval", "exec", "compile", "__import__"}
_FORBIDDEN_MODULES = {"pickle", "cPickle", "dill", "marshal", "shelve", "joblib"}


def problems_in(source: str, name: str) -> list[str]:
    """Every forbidden import or call in one module's source (``name:line: what``)."""
    out = []
    for node in ast.walk(ast.parse(source, name)):
        if isinstance(node, ast.Import | ast.ImportFrom):
            mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [
                node.module or ""]
            for mod in mods:
                if mod.split(".")[0] in _FORBIDDEN_MODULES:
                    out.append(f"{name}:{node.lineno}: imports {mod}")
        if not isinstance(node, ast.Call):
            continue
        f = node.func
        if isinstance(f, ast.Name) and f.id in _FORBIDDEN_NAMES:
            out.append(f"{name}:{node.lineno}: calls {f.id}()")
        if isinstance(f, ast.Attribute) and isinstance(f.value, ast.Name):
            if (f.value.id, f.attr) in _FORBIDDEN_CALLS:
                out.append(f"{name}:{node.lineno}: calls {f.value.id}.{f.attr}()")
            if f.attr == "load" and f.value.id in ("np", "numpy"):
                for kw in node.keywords:
                    if kw.arg == "allow_pickle" and not (
                            isinstance(kw.value, ast.Constant) and kw.value.value is False):
                        out.append(f"{name}:{node.lineno}: np.load(allow_pickle=...)")
    return out


def test_runtime_never_unpickles_or_runs_code_from_data() -> None:
    found = []
    for path in sorted((REPO / "edge").rglob("*.py")):
        found += problems_in(path.read_text(encoding="utf-8"), str(path.relative_to(REPO)))
    assert found == []


def test_the_scanner_catches_each_kind() -> None:
    bad = ("import pickle\nfrom dill import loads\nx = pickle.loads(b'')\ny = eval('1')\n"
           "z = yaml.load(s)\nw = np.load(f, allow_pickle=True)\nv = torch.load(f)\n")
    found = problems_in(bad, "m.py")
    assert len(found) == 7, found
    assert problems_in("import yaml\nyaml.safe_load(s)\nnp.load(f)\n", "ok.py") == []


def test_service_runs_as_an_unprivileged_user() -> None:
    unit = (REPO / "deploy" / "systemd" / "edge-slam.service").read_text()
    keys = dict(line.split("=", 1) for line in unit.splitlines()
                if "=" in line and not line.lstrip().startswith("#"))
    assert keys.get("User") not in (None, "", "root", "0")
    assert keys.get("Group") not in (None, "", "root", "0")
    assert keys.get("NoNewPrivileges") == "yes"
    assert keys.get("ProtectSystem") == "strict"
