# The coordinator: one replica (its job store is a single-writer redb file) with the store on
# a PersistentVolumeClaim, so a rescheduled coordinator resumes its jobs.
apiVersion: v1
kind: Service
metadata:
  name: clothfit-coordinator
  labels:
    app.kubernetes.io/name: clothfit
    app.kubernetes.io/component: coordinator
spec:
  selector:
    app.kubernetes.io/name: clothfit
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
      appProtocol: grpc
    # A metrics port, once there is one, goes here too.
---
# The StatefulSet's governing Service: a stable DNS name for the pod itself.
apiVersion: v1
kind: Service
metadata:
  name: clothfit-coordinator-pods
  labels:
    app.kubernetes.io/name: clothfit
    app.kubernetes.io/component: coordinator
spec:
  clusterIP: None
  selector:
    app.kubernetes.io/name: clothfit
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 50051
      targetPort: grpc
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: clothfit-coordinator
  labels:
    app.kubernetes.io/name: clothfit
    app.kubernetes.io/component: coordinator
spec:
  serviceName: clothfit-coordinator-pods
  replicas: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: clothfit
      app.kubernetes.io/component: coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: clothfit
        app.kubernetes.io/component: coordinator
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        # The volume is made writable for the image's user.
        fsGroup: 10001
      terminationGracePeriodSeconds: 30
      containers:
        - name: coordinator
          image: clothfit-coordinator:latest
          imagePullPolicy: IfNotPresent
          # The image's entrypoint is clothfit-coordinator: these are its flags.
          args:
            - --listen=0.0.0.0:50051
            - --data=/var/lib/clothfit
            - --heartbeat-ms=1000
            - --worker-timeout-ms=5000
            - --eval-deadline-s=900
            # TLS and tokens: mount a Secret (certificates, token file) and add their flags.
          env:
            - name: RUST_LOG
              value: info
          ports:
            - name: grpc
              containerPort: 50051
          readinessProbe:
            grpc:
              port: 50051
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 50051
            initialDelaySeconds: 10
            periodSeconds: 10
            failureThreshold: 3
          resources:
            requests:
              cpu: 250m
              memory: 256Mi
            limits:
              cpu: "1"
              # Every job's scene is held in memory while it runs.
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /var/lib/clothfit
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 1Gi
