# The master: one replica, its Service for the slaves, scenes and frames on a volume.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: brewster-master
  labels: { app: brewster, role: master }
spec:
  replicas: 1
  selector:
    matchLabels: { app: brewster, role: master }
  template:
    metadata:
      labels: { app: brewster, role: master }
    spec:
      containers:
        - name: master
          image: brewster:latest
          args: ["master", "--listen", "0.0.0.0:7878", "--token-file", "/secrets/token/token", "--tls-cert", "/secrets/tls/tls.crt", "--tls-key", "/secrets/tls/tls.key", "--min-slaves", "2", "scenes/orbit.rhai", "--out-dir", "/data/out", "--stats-json", "/data/out/stats.json"]
          ports:
            - containerPort: 7878
          volumeMounts:
            - { name: token, mountPath: /secrets/token, readOnly: true }
            - { name: tls, mountPath: /secrets/tls, readOnly: true }
            - { name: data, mountPath: /data }
      volumes:
        - name: token
          secret: { secretName: brewster-token, defaultMode: 0400 }
        - name: tls
          secret: { secretName: brewster-tls, defaultMode: 0400 }
        - name: data
          persistentVolumeClaim: { claimName: brewster-data }
---
apiVersion: v1
kind: Service
metadata:
  name: brewster-master
spec:
  selector: { app: brewster, role: master }
  ports:
    - port: 7878
      targetPort: 7878
