# One pod = one viapoint process = 2 planning workers on 2 CPUs, the shape
# measured in BENCHMARKS.md ("The service under load"). Pods are stateless
# and interchangeable: any of them answers any request with the same bytes.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: viapoint
  labels:
    app.kubernetes.io/name: viapoint
    app.kubernetes.io/component: planner
spec:
  # No `replicas`: the HorizontalPodAutoscaler owns the count, and a fixed
  # number here would reset it on every apply.
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: viapoint
  strategy:
    type: RollingUpdate
    rollingUpdate:
      # Add a new pod before taking an old one away: capacity never drops
      # during a roll-out.
      maxSurge: 1
      maxUnavailable: 0
  template:
    metadata:
      labels:
        app.kubernetes.io/name: viapoint
        app.kubernetes.io/component: planner
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /metrics
    spec:
      automountServiceAccountToken: false
      # preStop (5 s) + the service's own shutdown: drain
      # (VIAPOINT_SHUTDOWN_DRAIN_MS, 5 s: not ready, still serving) + grace
      # (VIAPOINT_SHUTDOWN_GRACE_MS, 20 s: every admitted request answered)
      # + 5 s to exit: Kubernetes only sends SIGKILL after the service has
      # had its full sequence (docs/service.md "Shutdown").
      terminationGracePeriodSeconds: 35
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: viapoint
      containers:
        - name: viapoint
          image: viapoint:0.1.0
          imagePullPolicy: IfNotPresent
          args: ["serve"]
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
          env:
            - name: VIAPOINT_BIND
              value: "0.0.0.0:8080"
            # One planning worker per CPU of the limit (the Downward API
            # rounds up to whole CPUs): planning is CPU-bound, more workers
            # would only queue inside the kernel instead of in the service.
            - name: VIAPOINT_WORKERS
              valueFrom:
                resourceFieldRef:
                  containerName: viapoint
                  resource: limits.cpu
                  divisor: "1"
            # Admitted requests wait at most about (workers + queue) plans;
            # past that they wait in the waiting room in arrival order, at
            # most VIAPOINT_MAX_WAIT_MS, then a 503 and the client retries
            # (another pod, after Retry-After).
            - name: VIAPOINT_QUEUE
              value: "64"
            # Bytes of bodies and answers in flight (docs/service.md
            # "Memory"): with it, peak RSS <= 25 MiB + 128 MiB + workers x
            # 8 MiB + 32 MiB slack = 201 MiB for 2 workers, under the
            # memory limit below; change the two together.
            - name: VIAPOINT_MAX_INFLIGHT_BYTES
              value: "134217728"
            - name: VIAPOINT_SHUTDOWN_DRAIN_MS
              value: "5000"
            - name: VIAPOINT_SHUTDOWN_GRACE_MS
              value: "20000"
          resources:
            # CPU: whole CPUs, requests = limits, so the pod plans at the
            # rate BENCHMARKS.md measured for 2 cores and the HPA's
            # utilisation means what it says. Memory: the process peaked at
            # 25 MiB under every load-test run (request 64Mi); large
            # requests in flight are bounded by VIAPOINT_MAX_INFLIGHT_BYTES,
            # so the limit follows the formula above (201 MiB) with room to
            # spare. docs/deploy.md has the arithmetic.
            requests:
              cpu: "2"
              memory: 64Mi
            limits:
              cpu: "2"
              memory: 256Mi
          readinessProbe:
            # 503 from the moment SIGTERM arrives: the pod leaves the
            # Service's endpoints while it finishes what it has.
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 2
          livenessProbe:
            # Answered on the async runtime, never queued behind plans, so
            # it stays fast at full load (see BENCHMARKS.md).
            httpGet:
              path: /healthz
              port: http
            initialDelaySeconds: 2
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          lifecycle:
            preStop:
              # Keep accepting for a few seconds after Kubernetes decided to
              # stop the pod, until every node and load balancer has dropped
              # it from the endpoints; then SIGTERM starts the drain.
              exec:
                command: ["sleep", "5"]
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            runAsNonRoot: true
            capabilities:
              drop: ["ALL"]
