#!/usr/bin/env bash
# Makes what deploy/compose/compose.yaml reads from deploy/compose/secrets/
# (never committed): the token file and the services' own token, a CA and a
# certificate for every service's name, and the database and Grafana
# passwords. Existing files are kept; delete one to make it again.
# Needs openssl and the tandem CLI (`./dev tandem` builds it).
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
root="$(cd "$here/../.." && pwd)"
out="$here/secrets"
mkdir -p "$out"
chmod 700 "$out"
tandem() { "$root/dev" tandem "$@"; }

[ -f "$out/postgres-password" ] || openssl rand -hex 24 > "$out/postgres-password"
[ -f "$out/grafana-admin-password" ] || openssl rand -hex 16 > "$out/grafana-admin-password"

if [ ! -f "$out/tokens.json" ]; then
  # The services call each other with this token; the researcher's and the
  # admin's are printed once, for the lab to keep.
  tandem token add services --role admin --tokens "$out/tokens.json" > "$out/service-token"
  echo "researcher token: $(tandem token add researcher --role researcher --tokens "$out/tokens.json")"
  echo "admin token:      $(tandem token add admin --role admin --tokens "$out/tokens.json")"
fi

if [ ! -f "$out/tls.crt" ]; then
  openssl req -x509 -newkey rsa:3072 -nodes -days 825 -subj "/CN=Tandem lab CA" \
    -keyout "$out/ca.key" -out "$out/ca.crt" 2>/dev/null
  openssl req -newkey rsa:3072 -nodes -subj "/CN=tandem" \
    -keyout "$out/tls.key" -out "$out/tls.csr" 2>/dev/null
  printf 'subjectAltName=DNS:localhost,DNS:orchestrator,DNS:agent,DNS:encoder,DNS:trainer,DNS:gateway,IP:127.0.0.1\n' > "$out/san.ext"
  openssl x509 -req -in "$out/tls.csr" -CA "$out/ca.crt" -CAkey "$out/ca.key" -CAcreateserial \
    -days 825 -extfile "$out/san.ext" -out "$out/tls.crt" 2>/dev/null
  rm -f "$out/tls.csr" "$out/san.ext"
fi
# The containers run as uid 10001 and read the secrets' files.
chmod 644 "$out"/*
echo "secrets in $out"
