# Slices of a pppm or pt render as an Indexed Job: pod i renders passes PASSES*i/SLICES .. PASSES*(i+1)/SLICES
# into the shared volume, resuming its checkpoint if a previous pod of the same index left one.
# Set the image, the scene, PASSES and SLICES (SLICES must equal `completions`), then `kubectl apply -f`.
apiVersion: batch/v1
kind: Job
metadata:
  name: caustic-slices
spec:
  completionMode: Indexed
  completions: 16
  parallelism: 8
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: slice
          image: REGISTRY/caustic:TAG
          command: ["/bin/sh", "-c"]
          args:
            - |
              set -e
              i=$JOB_COMPLETION_INDEX
              start=$((PASSES * i / SLICES)); end=$((PASSES * (i + 1) / SLICES))
              ck=$(printf '/renders/slice-%08d-%08d.ckpt' "$start" "$end")
              if [ -f "$ck" ]; then
                exec caustic resume "$ck" --passes $((end - start)) --quiet
              fi
              exec caustic render "$SCENE" --passes "$start..$end" --checkpoint "$ck" \
                -o "${ck%.ckpt}.exr" --quiet $OPTIONS
          env:
            - { name: SCENE, value: /scenes/torus-glass-cube/scene.toml }
            - { name: PASSES, value: "256" }
            - { name: SLICES, value: "16" }
            - { name: OPTIONS, value: "--integrator pppm --resolution 1024x1024 --photons 2M --seed 1" }
          resources:
            requests: { cpu: "2", memory: 2Gi }
            limits: { cpu: "2", memory: 4Gi }
          volumeMounts:
            - { name: renders, mountPath: /renders }
      volumes:
        - name: renders
          persistentVolumeClaim: { claimName: caustic-renders }
