# Merges the slices of caustic-slices into /renders/out.exr and /renders/out.png; apply it once that Job is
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
            - exec caustic merge /renders/slice-*.ckpt -o /renders/out.exr -o /renders/out.png --checkpoint /renders/merged.ckpt
          volumeMounts:
            - { name: renders, mountPath: /renders }
      volumes:
        - name: renders
          persistentVolumeClaim: { claimName: caustic-renders }
