# A sweep sharded over a Kubernetes Indexed Job: pod K runs shard K of 4 with the same `tita`
# binary, unchanged; Kubernetes gives each pod its index in JOB_COMPLETION_INDEX and `tita
# sweep --shard-count 4` reads it. No scheduler of our own: the Job controller retries a pod
# that fails (backoffLimitPerIndex) and the shards land in one volume.
#
# The image is yours: any image with `tita` on its PATH (`cargo build --release -p tools`,
# then copy target/release/tita). The workers are `tita` itself (`tita sweep worker`), so the
# one binary is all a pod needs; the URDF and the configuration are built in.
#
#   kubectl apply -f docs/cluster/sweep-indexed-job.yaml
#   kubectl wait --for=condition=complete job/tita-sweep --timeout=2h
#   # then, in any pod that mounts the volume (or after copying the shards out):
#   tita sweep merge /results/shard-0 /results/shard-1 /results/shard-2 /results/shard-3 \
#       --out /results/merged
apiVersion: batch/v1
kind: Job
metadata:
  name: tita-sweep
spec:
  completionMode: Indexed
  completions: 4          # the number of shards: keep it equal to --shard-count
  parallelism: 4
  backoffLimitPerIndex: 2
  # A replacement pod starts only once the failed one is gone (the shard's folder is locked
  # while a sweep runs in it: a second one would be refused).
  podReplacementPolicy: Failed
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: registry.example.com/tita:latest
          command: ["sh", "-c"]
          # --resume: a retried pod continues the rows its failed attempt finished.
          args:
            - >-
              tita sweep --grid x=-1:3:0.25,y=-1.5:1.5:0.25,z=0.2:1.4:0.2
              --shard-count 4 --out /results/shard-$JOB_COMPLETION_INDEX
              $( [ -f /results/shard-$JOB_COMPLETION_INDEX/sweep.partial.json ] && echo --resume )
          resources:
            # `--jobs` defaults to the cores the container may use (its CPU limit).
            requests: { cpu: "2", memory: 1Gi }
            limits: { cpu: "2", memory: 2Gi }
          volumeMounts:
            - { name: results, mountPath: /results }
      volumes:
        - name: results
          persistentVolumeClaim:
            claimName: tita-sweep-results   # ReadWriteMany, shared by the pods
