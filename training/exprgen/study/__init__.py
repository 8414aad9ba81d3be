"""Rating studies from the admin's side: making stimuli from face photos and uploading them to a study server.

    exprgen study add-stimuli --study 3 --server http://127.0.0.1:8000 --token-file admin.token \\
        --consent-file consent.json --label joy photo.jpg
"""
