# The merge of a collection run (batch-job.yaml), once its Job is complete: every shard's records
# in /data/out become one table (batch.md, batch.json, batch.csv) and a report page.
#   kubectl wait --for=condition=complete --timeout=24h job/elevate3d-batch
#   kubectl apply -f merge-job.yaml
apiVersion: batch/v1
kind: Job
metadata:
  name: elevate3d-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: elevate3d:latest
          command:
            - elevate3d
            - batch
            - --merge
            - /data/out
            - --report
            - /data/out/report
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: elevate3d-data
