# Kubernetes Indexed Job: `completions` pods, pod I bakes shard I of N.
# The job manifest and the output live on a shared volume (here a PVC named
# haze-assets); an image with haze-bake on its PATH is assumed.
apiVersion: batch/v1
kind: Job
metadata:
  name: haze-bake
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 16          # a retried pod resumes: unchanged assets are skipped
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: bake
          image: registry.example/haze:0.1.0
          resources:
            requests: {cpu: "2", memory: 2Gi}
          command: ["sh", "-c"]
          args:
            - >-
              haze-bake --manifest /assets/jobs.json -o /assets/out
              --shard "${JOB_COMPLETION_INDEX}/8" --threads 2 --json
          volumeMounts:
            - {name: assets, mountPath: /assets}
      volumes:
        - name: assets
          persistentVolumeClaim: {claimName: haze-assets}
