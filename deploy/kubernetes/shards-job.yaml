# The N shards of one video as a Kubernetes Indexed Job (issue 18): pod I runs
# `shimmer detect INPUT --shard I/N`, I being the pod's $JOB_COMPLETION_INDEX. Then run
# merge-job.yaml (Kubernetes has no job dependencies: see README.md). Edit the image, the input,
# N (completions, parallelism and SHIMMER_SHARDS) and the volume; the requests are the measured
# needs of a shard of a 297-frame 413 × 178 clip in 4 shards, 0.77 GiB (bench/README.md, "Shards";
# about 100 bytes per pixel and frame read: scale them with your shards).
apiVersion: batch/v1
kind: Job
metadata:
  name: shimmer-shards
  labels:
    app.kubernetes.io/name: shimmer
    app.kubernetes.io/component: shard
spec:
  completionMode: Indexed
  completions: 4
  parallelism: 4
  # A failed pod is retried; a retried shard that finds its finished output skips its work.
  backoffLimit: 8
  template:
    metadata:
      labels:
        app.kubernetes.io/name: shimmer
        app.kubernetes.io/component: shard
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          # An image with `shimmer` and `ffmpeg` on its PATH (not published by the project).
          image: shimmer:latest
          imagePullPolicy: IfNotPresent
          env:
            - name: SHIMMER_SHARDS
              value: "4"
            - name: INPUT
              value: /data/street.mp4
            - name: OUT
              value: /data/runs/street
            - name: RAYON_NUM_THREADS
              value: "2"
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec shimmer detect "$INPUT" --out "$OUT/shard-$JOB_COMPLETION_INDEX"
              --shard "$JOB_COMPLETION_INDEX/$SHIMMER_SHARDS" --no-report --quiet
          resources:
            requests:
              cpu: "2"
              memory: 1Gi
            limits:
              memory: 2Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: shimmer-data
