# The GPU side: the FLUX.1-Depth / Marigold worker (deploy/flux-worker/server.py) as a Deployment
# behind a Service, which the batch pods reach as http://elevate3d-worker:8000 (run.endpoint).
# One call runs at a time per GPU (--slots 1) and at most 16 wait (--max-queue); beyond that a
# call is answered 503 with Retry-After before its body is read, and elevate3d's client retries
# after the time it names (remote.retries). A call that waits more than --request-timeout for the
# GPU is answered 503 too. Scale with `replicas` (the Service spreads the connections).
# The image is deploy/flux-worker with requirements.txt installed; the weights are downloaded
# into HF_HOME on the volume on first start (see deploy/flux-worker/README.md).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: elevate3d-worker
spec:
  replicas: 1
  selector:
    matchLabels:
      app: elevate3d-worker
  template:
    metadata:
      labels:
        app: elevate3d-worker
    spec:
      containers:
        - name: worker
          image: elevate3d-flux-worker:latest
          command:
            - python3
            - /worker/server.py
            - --host
            - 0.0.0.0
            - --port
            - "8000"
            - --slots
            - "1"
            - --max-queue
            - "16"
            - --request-timeout
            - "600"
          env:
            - name: HF_HOME
              value: /models/hf
          ports:
            - name: http
              containerPort: 8000
          readinessProbe:
            httpGet:
              path: /v2/health/ready
              port: http
            periodSeconds: 10
          livenessProbe:
            httpGet:
              path: /v2/health/live
              port: http
            initialDelaySeconds: 600
            periodSeconds: 30
          resources:
            limits:
              nvidia.com/gpu: 1
          volumeMounts:
            - name: models
              mountPath: /models
      volumes:
        - name: models
          persistentVolumeClaim:
            claimName: elevate3d-models
---
apiVersion: v1
kind: Service
metadata:
  name: elevate3d-worker
spec:
  selector:
    app: elevate3d-worker
  ports:
    - name: http
      port: 8000
      targetPort: http
