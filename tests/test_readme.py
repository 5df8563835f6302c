"""The README's library example runs as written (with a shorter period)."""
import re
from pathlib import Path


def test_readme_example_runs(tmp_path, monkeypatch):
    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    code = re.findall(r"```python\n(.*?)```", text, re.S)[0]
    monkeypatch.chdir(tmp_path)
    exec(compile(code.replace("period=90.0", "period=15.0"), "README.md", "exec"), {})
    assert (tmp_path / "r.json").exists()


def test_profiles_file_matches_builtin_defaults():
    import sys

    if sys.version_info >= (3, 11):
        import tomllib
    else:  # pragma: no cover
        import tomli as tomllib
    from uavcvx.profiles import DEFAULT_PROFILES

    path = Path(__file__).resolve().parents[1] / "solvers" / "profiles.toml"
    assert tomllib.loads(path.read_text()) == DEFAULT_PROFILES
