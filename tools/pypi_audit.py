"""Known vulnerabilities of the installed packages, for ``make audit``.

Runs ``pip-audit`` (PyPI's advisory data, one query per installed package and version). Where
the index this machine reaches does not serve PyPI's per-version JSON (``/pypi/NAME/VERSION/json``
answers 404 on a mirror that serves only ``/pypi/NAME/json``), pip-audit skips every package as
"not found on PyPI" and would still print "No known vulnerabilities found". This script does
not take that for a clean audit: for each skipped package it reads the project JSON, whose
``vulnerabilities`` are those of the latest release, and so audits every package installed at
its latest version; the others are listed as not audited.

Exit status: 1 if a known vulnerability affects an installed version; with ``--require-all``,
2 if some package could not be audited at all (and none is known vulnerable); else 0. The
project itself (an editable install, not on PyPI) is left out.

Usage: ``python tools/pypi_audit.py [--require-all] [extra pip-audit flags]``.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import urllib.error
import urllib.request

PROJECT_JSON = "https://pypi.org/pypi/{name}/json"


def pip_audit(flags: list[str]) -> dict:
    completed = subprocess.run(
        [sys.executable, "-m", "pip_audit", "--skip-editable", "--progress-spinner", "off",
         "--format", "json", *flags], capture_output=True, text=True)
    if completed.returncode not in (0, 1) or not completed.stdout.strip():
        sys.stderr.write(completed.stderr)
        raise SystemExit(f"pip-audit failed (exit status {completed.returncode})")
    return json.loads(completed.stdout)


def _skipped_version(reason: str) -> str:
    # pip-audit gives no version for a skipped package, only its reason: "... name (1.2.3)"
    found = re.search(r"\(([^()]+)\)\s*$", reason)
    return found.group(1) if found else "?"


def project_json(name: str) -> dict | None:
    try:
        with urllib.request.urlopen(PROJECT_JSON.format(name=name), timeout=60) as answer:
            return json.load(answer)
    except (urllib.error.URLError, TimeoutError, ValueError):
        return None


def main(flags: list[str]) -> int:
    require_all = "--require-all" in flags
    report = pip_audit([flag for flag in flags if flag != "--require-all"])
    vulnerable: list[tuple[str, str, str, str]] = []
    audited: list[str] = []
    not_audited: list[tuple[str, str, str]] = []
    for dependency in report.get("dependencies", []):
        name = dependency["name"]
        version = dependency.get("version") or _skipped_version(dependency.get("skip_reason", ""))
        if "skip_reason" not in dependency:
            audited.append(name)
            for vuln in dependency.get("vulns", []):
                vulnerable.append((name, version, vuln["id"], ", ".join(vuln.get("fix_versions", []))))
            continue
        if "editable" in dependency["skip_reason"]:
            continue
        if "not found on PyPI" not in dependency["skip_reason"]:
            not_audited.append((name, version, dependency["skip_reason"]))
            continue
        data = project_json(name)
        if data is None:
            not_audited.append((name, version, "project JSON unreachable"))
            continue
        latest = data["info"]["version"]
        if latest != version:
            not_audited.append((name, version, f"not the latest release ({latest}); the index "
                                               "serves no per-version advisories"))
            continue
        audited.append(name)
        for vuln in data.get("vulnerabilities") or []:
            if vuln.get("withdrawn"):
                continue
            vulnerable.append((name, version, vuln.get("id", "?"),
                               ", ".join(vuln.get("fixed_in") or [])))
    for name, version, ident, fixes in vulnerable:
        print(f"VULNERABLE {name} {version}: {ident} (fixed in {fixes or 'no release yet'})")
    for name, version, reason in not_audited:
        print(f"not audited {name} {version}: {reason}")
    print(f"{len(audited)} packages audited, {len(vulnerable)} known vulnerabilities, "
          f"{len(not_audited)} packages not audited")
    if vulnerable:
        return 1
    return 2 if not_audited and require_all else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
