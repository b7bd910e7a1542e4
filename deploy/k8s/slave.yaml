# Slaves: scale with `kubectl scale deployment/brewster-slave --replicas=N`.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: brewster-slave
  labels: { app: brewster, role: slave }
spec:
  replicas: 4
  selector:
    matchLabels: { app: brewster, role: slave }
  template:
    metadata:
      labels: { app: brewster, role: slave }
    spec:
      containers:
        - name: slave
          image: brewster:latest
          args: ["slave", "--connect", "brewster-master:7878", "--token-file", "/secrets/token/token", "--tls-ca", "/secrets/tls/tls.crt", "--memory-mb", "3072"]
          resources:
            requests: { cpu: "2", memory: 4Gi }
            limits: { memory: 5Gi }
          volumeMounts:
            - { name: token, mountPath: /secrets/token, readOnly: true }
            - { name: tls, mountPath: /secrets/tls, readOnly: true }
      volumes:
        - name: token
          secret: { secretName: brewster-token, defaultMode: 0400 }
        - name: tls
          secret: { secretName: brewster-tls, items: [{ key: tls.crt, path: tls.crt }] }
