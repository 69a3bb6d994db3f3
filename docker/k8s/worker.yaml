# The workers: stateless, so a Deployment, scaled on CPU by the HorizontalPodAutoscaler below.
# Each advertises its pod IP to the coordinator, which calls it there.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: clothfit-worker
  labels:
    app.kubernetes.io/name: clothfit
    app.kubernetes.io/component: worker
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: clothfit
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: clothfit
        app.kubernetes.io/component: worker
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
      # A stopping worker finishes the evaluations it holds; longer ones move to other workers.
      terminationGracePeriodSeconds: 60
      containers:
        - name: worker
          image: clothfit-worker:latest
          imagePullPolicy: IfNotPresent
          args:
            - --listen=0.0.0.0:50061
            - --coordinator=http://clothfit-coordinator:50051
            - --advertise=http://$(POD_IP):50061
            # As many candidates at once as the CPU limit allows.
            - --threads=2
          env:
            - name: POD_IP
              valueFrom:
                fieldRef:
                  fieldPath: status.podIP
            - name: RUST_LOG
              value: info
          ports:
            - name: grpc
              containerPort: 50061
          readinessProbe:
            grpc:
              port: 50061
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 50061
            initialDelaySeconds: 10
            periodSeconds: 10
            # A worker busy on every core still answers: the probe runs on its own threads.
            failureThreshold: 3
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
            limits:
              cpu: "2"
              # The scene cache is bounded at --max-cache-mib (1024) on top of the evaluations.
              memory: 2Gi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
---
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: clothfit-worker
  labels:
    app.kubernetes.io/name: clothfit
    app.kubernetes.io/component: worker
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: clothfit-worker
  minReplicas: 2
  maxReplicas: 16
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    # Scaling down stops workers mid-candidate; wait until the load has really gone.
    scaleDown:
      stabilizationWindowSeconds: 300
