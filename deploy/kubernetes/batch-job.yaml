# The CPU side of a collection run: a Kubernetes Indexed Job, one shard per completion index.
# Kubernetes exports the pod's index as JOB_COMPLETION_INDEX but not the count, so the count is
# given as ELEVATE3D_SHARD_COUNT and must equal spec.completions (a test checks that it does).
# `elevate3d batch` reads both and logs "shard i of N (JOB_COMPLETION_INDEX=i,
# ELEVATE3D_SHARD_COUNT=N)". Every pod writes only its own objects' folders under /data/out (a
# ReadWriteMany volume), so pods never clash; a retried pod skips the objects it finished.
# The models are the GPU worker's (worker.yaml), reached through its Service.
#   kubectl apply -f worker.yaml -f batch-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/elevate3d-batch
#   kubectl apply -f merge-job.yaml
apiVersion: batch/v1
kind: Job
metadata:
  name: elevate3d-batch
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: batch
          image: elevate3d:latest
          command:
            - elevate3d
            - batch
            - /data/manifest.csv
            - -o
            - /data/out
            - --timeout-per-object
            - "7200"
            - --set
            - run.backend=remote
            - --set
            - run.endpoint=http://elevate3d-worker:8000
          env:
            - name: ELEVATE3D_SHARD_COUNT
              value: "8"
            - name: OMP_NUM_THREADS
              value: "4"
          resources:
            requests:
              cpu: "4"
              memory: 16Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: elevate3d-data
