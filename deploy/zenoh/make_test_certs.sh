#!/usr/bin/env bash
# Make a throw-away certificate authority and certificates for mutual TLS tests.
#
#   deploy/zenoh/make_test_certs.sh OUTDIR [ROUTER_NAME] [CLIENT_ID ...]
#
# Writes OUTDIR/ca.pem (+ ca.key), OUTDIR/router.pem/.key (server and client auth; subject
# alternative names ROUTER_NAME, localhost and 127.0.0.1) and, for every CLIENT_ID (default:
# cam0 cam1 listener), OUTDIR/<id>.pem/.key whose common name is the id: the router's access
# control list matches devices by that common name. EC P-256 keys, PKCS#8, valid 30 days.
# Needs openssl. For production use your own PKI; these keys are for tests only.
set -euo pipefail
out=${1:?usage: make_test_certs.sh OUTDIR [ROUTER_NAME] [CLIENT_ID ...]}
router=${2:-router}
shift $(( $# >= 2 ? 2 : 1 ))
clients=("$@")
[ ${#clients[@]} -eq 0 ] && clients=(cam0 cam1 listener)
mkdir -p "$out"
cd "$out"
key() { openssl genpkey -algorithm EC -pkeyopt ec_paramgen_curve:P-256 -out "$1" 2>/dev/null; }

key ca.key
openssl req -x509 -new -key ca.key -sha256 -days 30 -subj "/CN=edge-slam test CA" \
  -addext "basicConstraints=critical,CA:TRUE" -addext "keyUsage=critical,keyCertSign,cRLSign" \
  -out ca.pem 2>/dev/null

sign() {  # name cn extensions
  key "$1.key"
  openssl req -new -key "$1.key" -subj "/CN=$2" -out "$1.csr" 2>/dev/null
  printf '%s\n' "$3" > "$1.ext"
  openssl x509 -req -in "$1.csr" -CA ca.pem -CAkey ca.key -CAcreateserial -days 30 -sha256 \
    -extfile "$1.ext" -out "$1.pem" 2>/dev/null
  rm -f "$1.csr" "$1.ext"
}

sign router "$router" "basicConstraints=CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=serverAuth,clientAuth
subjectAltName=DNS:$router,DNS:localhost,IP:127.0.0.1"
for id in "${clients[@]}"; do
  sign "$id" "$id" "basicConstraints=CA:FALSE
keyUsage=critical,digitalSignature
extendedKeyUsage=clientAuth,serverAuth
subjectAltName=DNS:$id"
done
rm -f ca.srl
echo "wrote $(ls | tr '\n' ' ')in $PWD"
