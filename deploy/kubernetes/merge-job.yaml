# Joins the shards of shards-job.yaml into one run (`shimmer merge`), once that job has
# completed: kubectl wait --for=condition=complete job/shimmer-shards, then apply this.
apiVersion: batch/v1
kind: Job
metadata:
  name: shimmer-merge
  labels:
    app.kubernetes.io/name: shimmer
    app.kubernetes.io/component: merge
spec:
  backoffLimit: 2
  template:
    metadata:
      labels:
        app.kubernetes.io/name: shimmer
        app.kubernetes.io/component: merge
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: shimmer:latest
          imagePullPolicy: IfNotPresent
          env:
            - name: SHIMMER_SHARDS
              value: "4"
            - name: OUT
              value: /data/runs/street
          command: ["/bin/sh", "-c"]
          args:
            - >-
              i=0; set --;
              while [ "$i" -lt "$SHIMMER_SHARDS" ]; do set -- "$@" "$OUT/shard-$i"; i=$((i + 1)); done;
              exec shimmer merge "$@" --out "$OUT/merged"
          resources:
            requests:
              cpu: "1"
              memory: 256Mi
            limits:
              memory: 1Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: shimmer-data
