# The merge after examples/kubernetes/indexed-job.yaml: checks that every
# tile is there under one configuration hash (else it names the missing
# ones and fails), then writes map.parquet and the figures into the volume.
apiVersion: batch/v1
kind: Job
metadata:
  name: slidemap-merge
spec:
  template:
    spec:
      restartPolicy: OnFailure
      containers:
        - name: merge
          image: slidemap:latest
          command: [slidemap, merge, /maps/map-4096]
          resources:
            requests: {cpu: "2", memory: 16Gi}
          volumeMounts:
            - {name: maps, mountPath: /maps}
      volumes:
        - name: maps
          persistentVolumeClaim: {claimName: slidemap-maps}
