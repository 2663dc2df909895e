#!/usr/bin/env bash
# Installs PostgreSQL's server binaries (Debian's postgresql-15) for the store's conformance suite, which starts
# throwaway clusters of its own (tests/pg_support: initdb and pg_ctl in a temporary directory, Unix socket only).
# Does nothing when /usr/lib/postgresql/*/bin/initdb already exists. No cluster of the package is created or started:
# the tests need the binaries only.
set -euo pipefail

if compgen -G '/usr/lib/postgresql/*/bin/initdb' >/dev/null; then
  exit 0
fi
as_root() { if [ "$(id -u)" -eq 0 ]; then "$@"; else sudo "$@"; fi; }
echo "pg-install: installing postgresql-15 (Debian package)"
if [ ! -e /etc/postgresql-common/createcluster.conf ]; then
  as_root mkdir -p /etc/postgresql-common
  echo 'create_main_cluster = false' | as_root tee /etc/postgresql-common/createcluster.conf >/dev/null
fi
as_root apt-get update -qq
DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq --no-install-recommends postgresql-15 >/dev/null
