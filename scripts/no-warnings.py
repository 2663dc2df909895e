#!/usr/bin/env python3
"""Reads cargo's `--message-format=json-diagnostic-rendered-ansi` on stdin, prints the diagnostics of this
workspace's crates and exits 1 if there were any (warnings included): scripts/test's first build, whose units the
test build then reuses without compiling them again (cargo replays a fresh unit's warnings, so they are seen too)."""
import json
import sys

found = 0
for line in sys.stdin:
    try:
        msg = json.loads(line)
    except ValueError:
        continue
    if msg.get("reason") != "compiler-message" or not msg.get("package_id", "").startswith("path+"):
        continue
    if msg["message"]["level"] in ("warning", "error"):
        found += 1
        sys.stderr.write(msg["message"].get("rendered") or msg["message"]["message"] + "\n")
if found:
    sys.stderr.write(f"scripts/test: {found} warning(s) or error(s) in the workspace's crates (above)\n")
sys.exit(1 if found else 0)
