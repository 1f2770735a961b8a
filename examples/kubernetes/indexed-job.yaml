# A 4096 x 4096 fs x f0 map as a Kubernetes Indexed Job of 16 pods on a
# shared volume, then a merge Job.
#
#   kubectl apply -f examples/kubernetes/indexed-job.yaml
#   kubectl wait --for=condition=complete --timeout=24h job/slidemap-sweep
#   kubectl apply -f examples/kubernetes/merge-job.yaml
#
# Each pod is one shard: JOB_COMPLETION_INDEX (set by Kubernetes) of
# SLIDEMAP_SHARDS (set below, equal to completions). A pod that fails is
# restarted (backoffLimitPerIndex) and redoes only its own missing tiles.
# The image is any with the slidemap binary on PATH (see the README's
# set-up); the volume must be ReadWriteMany so that every pod sees it.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: slidemap-maps
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 20Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: slidemap-sweep
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 16
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: slidemap:latest
          command:
            - slidemap
            - sweep
            - --x=fs=0:3:4096
            - --y=f0=2:5:4096
            - --backend=cpu
            - --out=/maps/map-4096
          env:
            - name: SLIDEMAP_SHARDS
              value: "16"
          resources:
            requests: {cpu: "8", memory: 4Gi}
          volumeMounts:
            - {name: maps, mountPath: /maps}
      volumes:
        - name: maps
          persistentVolumeClaim: {claimName: slidemap-maps}
