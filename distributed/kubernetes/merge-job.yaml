# Merges the slices of caustic-slices into /work/out.exr and /work/out.png; apply it once that Job is
# complete (`kubectl wait --for=condition=complete job/caustic-slices --timeout=24h`).
apiVersion: batch/v1
kind: Job
metadata:
  name: caustic-merge
spec:
  backoffLimit: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: REGISTRY/caustic:TAG
          command: ["/bin/sh", "-c"]
          args:
            - exec caustic merge /work/slice-*.ckpt -o /work/out.exr -o /work/out.png --checkpoint /work/merged.ckpt
          volumeMounts:
            - { name: work, mountPath: /work }
      volumes:
        - name: work
          persistentVolumeClaim: { claimName: caustic-work }
