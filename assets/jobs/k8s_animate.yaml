# An animation as a Kubernetes Indexed Job: pod I of N renders part I of the frames
# (`raypack animate --shard I/N`) into one shared volume, 0000.png, 0001.png, ...
#
#   docker build -f assets/jobs/Dockerfile -t raypack:latest .   (then push it)
#   kubectl apply -f assets/jobs/k8s_animate.yaml
#
# The scene goes into the volume first, at scenes/scene.glb. Keep `completions` equal to the
# N of --shard. A pod that fails is retried; --resume skips the frames it had written.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: raypack-data
spec:
  accessModes:
    - ReadWriteMany
  resources:
    requests:
      storage: 50Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: raypack-animate
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 16
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: raypack
          image: raypack:latest
          command:
            - sh
            - -c
            - >-
              exec raypack animate /data/scenes/scene.glb -o /data/frames
              --fps 30 --size 1920x1080 --update auto --rebuild-every 60 --backend gpu
              --shard "$JOB_COMPLETION_INDEX/8" --resume
          resources:
            limits:
              nvidia.com/gpu: 1
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: raypack-data
