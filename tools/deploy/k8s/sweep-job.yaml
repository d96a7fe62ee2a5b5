# A chadc-sitl sweep as a Kubernetes Indexed Job: pod i runs shard (i+1)/N into
# /results/shard-(i+1)-of-N on a shared volume. A pod that is restarted resumes its shard
# (finished runs are skipped). When the Job is complete, run sweep-merge-job.yaml:
#
#   kubectl apply -f tools/deploy/k8s/sweep-job.yaml
#   kubectl wait --for=condition=complete --timeout=2h job/chadc-sweep
#   kubectl apply -f tools/deploy/k8s/sweep-merge-job.yaml
#
# The image must hold the chadc-sitl binary on PATH and the repository's mission/ directory at
# /work/mission (the spec's scenario paths are relative to the spec file). SHARDS below must equal
# `completions`. The volume must be writable by every pod at once (ReadWriteMany).
apiVersion: batch/v1
kind: Job
metadata:
  name: chadc-sweep
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 24
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: chadc-sitl:latest
          env:
            - name: SHARDS
              value: "8"
            - name: SPEC
              value: /work/mission/sweeps/paper-mc.toml
          # JOB_COMPLETION_INDEX (0-based) is set by Kubernetes in every pod of an Indexed Job.
          command: ["/bin/sh", "-c"]
          args:
            - >-
              k=$((JOB_COMPLETION_INDEX + 1));
              exec chadc-sitl sweep "$SPEC" --shard "$k/$SHARDS" --jobs 4
              --out "/results/shard-$k-of-$SHARDS"
          resources:
            requests:
              cpu: "4"
              memory: 256Mi
            limits:
              memory: 512Mi
          volumeMounts:
            - name: results
              mountPath: /results
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: chadc-sweep-results
