#!/usr/bin/env bash
# A throwaway PostgreSQL cluster for the scripts' tests, as tests/pg_support does for the Rust tests: initdb and
# pg_ctl (Debian's postgresql-15 from scripts/pg-install.sh, or FOFTSIM_PG_BIN, or the newest
# /usr/lib/postgresql/*/bin) in a fresh temporary directory, listening on a Unix socket in that directory only
# (listen_addresses = '': no TCP port at all), without fsync. Run as the `postgres` user when run as root
# (PostgreSQL refuses to run as root; the directory is then under /tmp, where that user can reach it).
#
#   url="$(scripts/pg-cluster.sh start [--watch PID])"   # prints postgres:///foftsim?host=<dir>&user=postgres
#   scripts/pg-cluster.sh psql "$url" -c 'SELECT 1'      # psql on that database, as the cluster's owner
#   scripts/pg-cluster.sh stop "$url"                    # stops the server (immediate) and removes the directory
#
# `start` creates the database `foftsim` and prints its URL (the socket directory is the URL's host and the
# cluster's directory: `stop` takes either). With `--watch PID`, a watchdog (a detached shell deaf to the terminal's
# signals) stops and removes the cluster once PID has ended, whatever ended it (kill -9 included); callers should
# still `stop` it in their EXIT trap. A failed start removes what it made and exits non-zero with the server's log.
set -euo pipefail

die() { echo "pg-cluster: $*" >&2; exit 1; }

find_bin() {
  if [ -n "${FOFTSIM_PG_BIN:-}" ]; then echo "$FOFTSIM_PG_BIN"; return; fi
  local best="" major
  for d in /usr/lib/postgresql/*/bin; do
    [ -x "$d/initdb" ] || continue
    major="$(basename "$(dirname "$d")")"
    if [ -z "$best" ] || [ "$major" -gt "$(basename "$(dirname "$best")")" ]; then best="$d"; fi
  done
  if [ -n "$best" ]; then echo "$best"; return; fi
  local initdb
  initdb="$(command -v initdb 2>/dev/null)" || die "PostgreSQL is not installed (no initdb in FOFTSIM_PG_BIN, \
/usr/lib/postgresql/*/bin or PATH): run scripts/pg-install.sh"
  dirname "$initdb"
}

bin="$(find_bin)"
if [ "$(id -u)" -eq 0 ]; then
  id postgres >/dev/null 2>&1 || die "running as root and there is no \`postgres\` user to run PostgreSQL as"
  as_owner() { runuser -u postgres -- "$@"; }
  as_owner_text="runuser -u postgres -- "
  parent=/tmp
else
  as_owner() { "$@"; }
  as_owner_text=""
  parent="${TMPDIR:-/tmp}"
fi

# The cluster's directory from a URL (its host= parameter) or the directory itself.
cluster_dir() {
  local arg="$1"
  case "$arg" in
    postgres://* | postgresql://*)
      arg="${arg#*host=}"
      arg="${arg%%&*}"
      ;;
  esac
  [ -n "$arg" ] && [ "$arg" != / ] || die "no cluster directory in '$1'"
  echo "$arg"
}

stop_dir() { # dir: stops the server if it runs and removes the directory
  local dir="$1"
  if [ -f "$dir/data/postmaster.pid" ]; then
    as_owner "$bin/pg_ctl" -D "$dir/data" -m immediate -w stop >/dev/null 2>&1 || true
  fi
  rm -rf "$dir"
}

start() {
  local watch=""
  while [ $# -gt 0 ]; do
    case "$1" in
      --watch) watch="${2:?--watch needs a pid}"; shift 2 ;;
      *) die "start: unknown argument $1" ;;
    esac
  done
  local dir
  dir="$(mktemp -d "$parent/foftsim-pg-XXXXXX")"
  # Until the URL is printed, any failure removes what was made.
  trap 'stop_dir "$dir"' EXIT
  if [ "$(id -u)" -eq 0 ]; then chown postgres: "$dir"; fi
  if [ -n "$watch" ]; then
    # The same watchdog as tests/pg_support: its own process group, so the caller's terminal signals miss it.
    setsid /bin/sh -c "trap '' INT HUP TERM QUIT; while kill -0 $watch 2>/dev/null; do sleep 0.2; done; \
      if [ -f '$dir/data/postmaster.pid' ]; then ${as_owner_text}'$bin/pg_ctl' -D '$dir/data' -m immediate -w stop \
      >/dev/null 2>&1; fi; rm -rf '$dir'" </dev/null >/dev/null 2>&1 &
  fi
  as_owner "$bin/initdb" -D "$dir/data" -U postgres -A trust -E UTF8 --no-locale --no-sync >"$dir/initdb.log" 2>&1 ||
    { cat "$dir/initdb.log" >&2; die "initdb failed"; }
  as_owner sh -c "cat >>'$dir/data/postgresql.conf'" <<CONF

# foftsim test cluster (scripts/pg-cluster.sh)
listen_addresses = ''
unix_socket_directories = '$dir'
fsync = off
synchronous_commit = off
full_page_writes = off
max_connections = 200
CONF
  if ! as_owner "$bin/pg_ctl" -D "$dir/data" -l "$dir/server.log" -w -t 60 start >/dev/null 2>&1; then
    cat "$dir/server.log" >&2 || true
    die "pg_ctl start failed"
  fi
  as_owner "$bin/psql" -X -q -v ON_ERROR_STOP=1 -h "$dir" -U postgres -d postgres -c 'CREATE DATABASE foftsim' >&2 ||
    die "cannot create the database foftsim"
  trap - EXIT
  echo "postgres:///foftsim?host=$dir&user=postgres"
}

case "${1:-}" in
  start) shift; start "$@" ;;
  stop) stop_dir "$(cluster_dir "${2:?stop needs the URL or the directory}")" ;;
  psql)
    dir="$(cluster_dir "${2:?psql needs the URL or the directory}")"
    shift 2
    as_owner "$bin/psql" -X -v ON_ERROR_STOP=1 -h "$dir" -U postgres -d foftsim "$@"
    ;;
  *) die "usage: $0 start [--watch PID] | stop URL|DIR | psql URL|DIR [psql args…]" ;;
esac
