# Merge the shards of tools/deploy/k8s/sweep-job.yaml (apply it once that Job is complete) into
# /results/merged: runs.csv, runs.parquet, summary.md and the box plots of the whole sweep.
apiVersion: batch/v1
kind: Job
metadata:
  name: chadc-sweep-merge
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: chadc-sitl:latest
          env:
            - name: SHARDS
              value: "8"
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec chadc-sitl sweep merge $(for k in $(seq 1 "$SHARDS"); do echo "/results/shard-$k-of-$SHARDS"; done)
              --out /results/merged
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: chadc-sweep-results
