# Token and TLS pair for the farm. Do not commit real values; create them with
#   head -c 32 /dev/urandom | base64 > token
#   brewster tls-cert --out-dir . --name brewster-master
#   kubectl create secret generic brewster-token --from-file=token
#   kubectl create secret tls brewster-tls --cert=cert.pem --key=key.pem
# This file documents their shape only.
apiVersion: v1
kind: Secret
metadata:
  name: brewster-token
type: Opaque
stringData:
  token: "replace-me"
---
apiVersion: v1
kind: Secret
metadata:
  name: brewster-tls
type: kubernetes.io/tls
stringData:
  tls.crt: "replace-me"
  tls.key: "replace-me"
